"""Every algorithm learns, acts, and survives a checkpoint round trip; the value pieces do what IRIS needs."""

import csv

import numpy as np
import pytest
import torch
from torch import nn

from iris_vision.algos import load_policy
from iris_vision.algos.networks import Critics
from iris_vision.algos.value import ActionValue
from iris_vision.training.run import train

from iris_helpers import tiny_config, write_lines

ALGOS = ["bc", "bc_rnn", "bcq", "iris", "iris_no_q", "iris_no_goal_vae"]
# (metric, factor): the imitation / reconstruction loss must fall at least this much in 150 steps
FALLS = {"bc": ("loss", 5), "bc_rnn": ("loss", 5), "bcq": ("action_recon", 3), "iris": ("actor_loss", 5),
         "iris_no_q": ("actor_loss", 5), "iris_no_goal_vae": ("actor_loss", 5)}


@pytest.fixture(scope="module")
def lines(tmp_path_factory):
    return write_lines(tmp_path_factory.mktemp("d") / "lines.hdf5", lengths=(30, 25, 3))


def logged(run_dir, key, version=0):
    with open(run_dir / "logs" / f"version_{version}" / "metrics.csv") as f:
        return [float(r[key]) for r in csv.DictReader(f) if r.get(key)]


@pytest.mark.parametrize("algo", ALGOS)
def test_overfits_and_round_trips(algo, lines, tmp_path):
    out = tmp_path / algo
    model = train(tiny_config(algo, max_steps=150, log_every=10, ckpt_every=150), lines, out, progress=False)
    key, factor = FALLS[algo]
    values = logged(out, key)
    assert values[-1] < values[0] / factor, f"{algo} {key}: {values[0]:.4f} -> {values[-1]:.4f}"
    if algo.startswith("iris"):
        goal = logged(out, "goal_loss")
        assert goal[-1] < goal[0], goal

    assert "optimizer_states" not in torch.load(out / "policy.ckpt", weights_only=True)  # a policy, not a resume point
    policy = load_policy(out / "policy.ckpt")
    assert policy.algo_name == algo and torch.equal(policy.obs_mean, model.obs_mean)
    obs = {"agent_pos": np.array([[3.0, 3.0], [110.0, 110.0]])}
    acts = []
    for p in (model, policy):
        p.reset()
        torch.manual_seed(0)
        acts.append(np.stack([p.select_action(obs) for _ in range(6)]))  # crosses an RNN/goal re-plan
    np.testing.assert_array_equal(acts[0], acts[1])
    assert acts[0].shape == (6, 2, 2) and np.abs(acts[0]).max() <= 1.0
    with pytest.raises(ValueError, match="'agent_pos' has width 3"):
        policy.select_action({"agent_pos": np.zeros((2, 3))})


def test_target_network_moves_by_tau():
    critics = Critics(3, 2, [8], num=2)
    for p in critics.online.parameters():
        nn.init.constant_(p, 1.0)
    for p in critics.target.parameters():
        nn.init.constant_(p, 0.0)
    critics.update_target(0.05)
    assert all(torch.allclose(p, torch.full_like(p, 0.05)) for p in critics.target.parameters())
    critics.update_target(0.05)
    assert all(torch.allclose(p, torch.full_like(p, 0.05 + 0.95 * 0.05)) for p in critics.target.parameters())


def test_training_step_updates_target_by_tau(lines, tmp_path):
    cfg = tiny_config("iris", max_steps=1)
    cfg["algo"]["critic"]["tau"] = 0.25
    torch.manual_seed(0)
    model = train(cfg, lines, tmp_path / "run", progress=False)
    # Rebuild the initial networks from the same seed to know the target before the step.
    import lightning as L

    from iris_vision.algos import algo_class

    L.seed_everything(0, verbose=False)
    fresh = algo_class("iris")(algo=cfg["algo"], spec=model.spec.to_dict(), action_dim=2, env_args=model.env_args)
    for t_new, t_old, online in zip(model.value.critics.target.parameters(), fresh.value.critics.target.parameters(),
                                    model.value.critics.online.parameters()):
        torch.testing.assert_close(t_new, 0.75 * t_old + 0.25 * online)


def test_terminal_transitions_are_not_bootstrapped():
    cfg = tiny_config("iris")["algo"]
    value = ActionValue(2, 2, cfg)
    target = value.critics.target  # the ensemble's stacked layers: weights[l] (num, in, out), biases[l] (num, 1, out)
    nn.init.zeros_(target.weights[-1])
    nn.init.constant_(target.biases[-1], 50.0)  # Q' = 50 everywhere, in every critic
    tr = {"obs": torch.zeros(2, 2), "action": torch.zeros(2, 2), "next_obs": torch.ones(2, 2),
          "return": torch.tensor([1.0, 0.0]), "discount": torch.tensor([0.0, 0.9])}
    assert (target.biases[-1] == 50.0).all()
    torch.testing.assert_close(value.td_target(tr), torch.tensor([1.0, 45.0]))


class _TwoRegions(nn.Module):
    """A goal decoder whose samples fall in two regions: dim 0 near -1 or near +1, by the sign of z_0."""

    def forward(self, x):
        z0 = x[..., :1]
        return torch.cat([torch.sign(z0) + 0.01 * z0, torch.zeros_like(z0)], dim=-1)


class _QFirstDim(nn.Module):
    """Two critics, both Q(s, a) = -(s_0 - 1)^2 + tiny action term: the region near s_0 = +1 is worth more."""

    def forward(self, x):
        return (-(x[..., :1] - 1.0) ** 2 + 1e-3 * x[..., 2:3]).unsqueeze(0).expand(2, *x.shape[:-1], 1)


def test_goal_selection_picks_the_higher_valued_region(lines, tmp_path):
    model = train(tiny_config("iris", max_steps=1), lines, tmp_path / "run", progress=False)
    model.goals.decoder = _TwoRegions()
    model.value.critics.online = _QFirstDim()
    model.cfg["goal"]["num_samples"] = 16
    torch.manual_seed(0)
    obs = torch.zeros(64, 2)
    samples = model.goals.sample(obs, 16)
    assert (samples[..., 0] > 0).any() and (samples[..., 0] < 0).any()  # both regions are proposed
    goals = model.propose_goals(obs)
    assert (goals[:, 0] > 0.9).all()


def test_no_q_and_regression_goals_skip_the_value(lines, tmp_path):
    no_q = train(tiny_config("iris_no_q", max_steps=1), lines, tmp_path / "a", progress=False)
    no_vae = train(tiny_config("iris_no_goal_vae", max_steps=1), lines, tmp_path / "b", progress=False)
    assert no_q.value is None and no_vae.value is None
    obs = torch.zeros(3, 2)
    torch.testing.assert_close(no_vae.propose_goals(obs), no_vae.propose_goals(obs))  # deterministic
    assert no_q.propose_goals(obs).shape == (3, 2)


def test_residual_goals_are_scaled_displacements(lines, tmp_path):
    cfg = tiny_config("iris", max_steps=1)
    cfg["algo"]["goal"]["residual"] = True
    model = train(cfg, lines, tmp_path / "run", progress=False)
    from iris_vision.data.sequence import DataConfig, SequenceDataModule

    dm = SequenceDataModule(DataConfig(path=str(lines), seq_length=4))
    torch.testing.assert_close(model.goal_scale, dm.displacement_std(4) / model.obs_std)
    s, g = torch.randn(5, 2), torch.randn(5, 2)
    torch.testing.assert_close(model.from_code(model.to_code(g, s), s), g)
    assert model.propose_goals(s).shape == (5, 2)


def test_select_action_acts_in_eval_mode_and_leaves_the_mode_it_found():
    from iris_vision.algos import algo_class
    from iris_vision.data.observations import ObsSpec

    spec = ObsSpec(mode="low_dim", keys=["agent_pos"], dims=[2]).to_dict()
    policy = algo_class("bcq")(algo=tiny_config("bcq")["algo"], spec=spec, action_dim=2, env_args={})
    seen = []
    policy.actor.register_forward_hook(lambda module, args, out: seen.append(module.training))
    obs = np.zeros((3, 2), np.float32)
    for mode in (True, False):  # training (an in-training evaluation), then eval (a rollout)
        policy.train(mode)
        policy.select_action(obs)
        assert seen.pop() is False  # acted in eval mode
        assert all(m.training is mode for m in policy.modules())  # and left every module as it was
