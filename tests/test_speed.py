"""The training speed levers change nothing that is learnt: same seed, same data, the same losses as
the code before them (fp32: to float rounding; bf16: within bf16 tolerance), the small task configs
build the very networks they built before, and checkpoints from before load.

Reference numbers: the losses of the first 6 steps of tiny IRIS and BCQ runs (fp32, 1 thread),
recorded with the code before the levers (commit ca7919a), and the seed-0 parameters of every
small task config's networks, hashed after stacking that code's per-critic weights.
"""

import hashlib

import lightning as L
import pytest
import torch
from torch import nn

from iris_common.precision import native_bf16
from iris_vision.algos import algo_class
from iris_vision.algos.config import load_config
from iris_vision.algos.networks import Critics, EnsembleMLP, LSTMActor, mlp
from iris_vision.data.sequence import DataConfig, SequenceDataModule
from iris_vision.training.run import seq_length

from iris_helpers import tiny_config, write_lines

KEYS = ["loss", "td", "q", "action_recon", "actor_loss", "goal_loss"]
BEFORE = {  # KEYS per step, from the code before the levers
    "iris": [[3.421709, 0.498408, -0.007503, 0.623602, 0.492416, 1.789206],
             [3.869111, 0.669129, 0.044234, 0.630992, 0.535269, 2.019904],
             [3.276425, 0.400586, 0.083518, 0.659933, 0.547572, 1.659133],
             [3.17648, 0.165219, 0.134263, 0.646305, 0.543205, 1.813887],
             [3.466519, 0.241291, 0.175247, 0.744312, 0.564496, 1.908529],
             [2.500655, 0.354293, 0.22091, 0.415461, 0.361205, 1.364152]],
    "bcq": [[0.968636, 0.145711, -0.011228, 0.760073, 0.090019],
            [1.041494, 0.255522, -0.00101, 0.737894, 0.044272],
            [0.998015, 0.124684, 0.022107, 0.837954, 0.002739],
            [0.818282, 0.010814, 0.034417, 0.780736, -0.030215],
            [0.946411, 0.109688, 0.043019, 0.817396, -0.05606],
            [0.61823, 0.077198, 0.024731, 0.521368, -0.033896]],
}
ALL_NETWORKS = ["actor", "goals", "value", "value_target"]


@pytest.fixture(scope="module")
def lines(tmp_path_factory):
    return write_lines(tmp_path_factory.mktemp("d") / "lines.hdf5", lengths=(30, 25, 3))


@pytest.fixture
def one_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


class Losses(L.Callback):
    def __init__(self):
        self.rows = []

    def on_train_batch_end(self, trainer, *args):
        self.rows.append([float(trainer.callback_metrics[k]) for k in KEYS if k in trainer.callback_metrics])


def losses(algo: str, path, precision: str = "32-true", steps: int = 6, **algo_settings) -> list[list[float]]:
    cfg = tiny_config(algo)
    cfg["algo"].update(algo_settings)
    L.seed_everything(0, verbose=False)
    dm = SequenceDataModule(DataConfig(path=str(path), obs_mode="low_dim", seq_length=seq_length(cfg["algo"]), batch_size=32,
                                       seed=0))
    model = algo_class(algo)(algo=cfg["algo"], spec=dm.spec.to_dict(), action_dim=dm.seq.action_dim, env_args=dm.env_args)
    model.fit_stats(dm)
    rec = Losses()
    L.Trainer(max_steps=steps, accelerator="cpu", precision=precision, logger=False, enable_checkpointing=False,
              enable_progress_bar=False, enable_model_summary=False, callbacks=[rec]).fit(model, datamodule=dm)
    return rec.rows


def close(a, b, rel: float, floor: float = 1e-3) -> bool:
    return all(abs(x - y) <= rel * max(abs(x), floor) for ra, rb in zip(a, b) for x, y in zip(ra, rb)) and len(a) == len(b)


@pytest.mark.parametrize("algo", ["iris", "bcq"])
def test_losses_are_those_of_the_code_before_the_levers(algo, lines, one_thread):
    """Stacked critic ensemble (one baddbmm per layer), foreach target update and fused Adam together."""
    got = losses(algo, lines)
    assert close(got, BEFORE[algo], rel=1e-4, floor=0.01), got  # the reference is rounded to 6 decimals


def test_fused_adam_gives_the_per_tensor_loop_s_losses(lines, one_thread):
    assert close(losses("iris", lines, fused_adam=True), losses("iris", lines, fused_adam=False), rel=1e-5)


@pytest.mark.skipif(not native_bf16(), reason="no native bf16 on this CPU: oneDNN has no bf16 LSTM here")
def test_per_network_precision(lines, one_thread):
    """Under bf16-mixed, networks listed in algo.fp32_networks run in fp32: all four listed is the fp32
    run; any choice stays within bf16 tolerance of it."""
    fp32 = BEFORE["iris"]
    assert close(losses("iris", lines, "bf16-mixed", fp32_networks=ALL_NETWORKS), fp32, rel=1e-4, floor=0.01)
    for listed in ([], ["goals", "value"], ["value_target"]):
        got = losses("iris", lines, "bf16-mixed", steps=2, fp32_networks=listed)
        assert close(got, fp32[:2], rel=0.05, floor=0.05), (listed, got)
        if not listed:
            assert not close(got, fp32[:2], rel=1e-5), "bf16 autocast had no effect: the comparison tests nothing"


def test_stacked_ensemble_is_the_per_critic_mlps_and_loads_their_checkpoints():
    torch.manual_seed(0)
    legacy = nn.ModuleList(mlp(9, [16, 8], 1) for _ in range(3))  # the layout of checkpoints before the stacking
    torch.manual_seed(0)
    stacked = EnsembleMLP(9, [16, 8], 1, 3)
    x = torch.randn(5, 4, 9)
    want = torch.stack([net(x) for net in legacy])
    torch.testing.assert_close(stacked(x), want)  # same seed, same weights
    torch.manual_seed(1)
    other = EnsembleMLP(9, [16, 8], 1, 3)
    assert not torch.allclose(other(x), want)
    other.load_state_dict(legacy.state_dict())  # old keys, stacked on load
    torch.testing.assert_close(other(x), want)
    critics = Critics(7, 2, [16, 8], num=3)
    old = {f"{part}.{k}": v for part in ("online", "target") for k, v in legacy.state_dict().items()}
    critics.load_state_dict(old)
    torch.testing.assert_close(critics.q(x[..., :7], x[..., 7:]), want.squeeze(-1))
    with pytest.raises(RuntimeError, match="size mismatch"):  # another shape is refused, not silently reshaped
        EnsembleMLP(9, [16, 4], 1, 3).load_state_dict(legacy.state_dict())


def test_actor_mlp_follows_the_lstm_and_an_empty_one_is_the_old_linear_head():
    assert list(LSTMActor(6, 2, 8, 1).state_dict()) == ["lstm.weight_ih_l0", "lstm.weight_hh_l0", "lstm.bias_ih_l0",
                                                         "lstm.bias_hh_l0", "head.weight", "head.bias"]
    actor = LSTMActor(6, 2, 8, 1, [32, 16])
    assert [m.out_features for m in actor.head if isinstance(m, nn.Linear)] == [32, 16, 2]
    out, _ = actor(torch.randn(3, 5, 6))
    assert out.shape == (3, 5, 2)


# (config file, observation width, algorithm) -> (sha256 of key:shape list, sha256 of the seed-0 values), first 16 hex
SMALL_NETWORKS = {
    ("configs/experiments/lift_small_train.yaml", 32, "iris"): ("0e58767fb3784dd4", "de3d81039710d47c"),
    ("configs/experiments/lift_small_train.yaml", 32, "iris_no_q"): ("037b7a083563410c", "37cf9928ef0daeed"),
    ("configs/experiments/lift_small_train.yaml", 32, "bc_rnn"): ("00a1f3e27d4809a6", "9b8ba5005d16258e"),
    ("configs/experiments/lift_small_train.yaml", 32, "bc"): ("849fe29e7b9981ec", "fa7df52a7bdaab95"),
    ("configs/experiments/lift_small_train.yaml", 32, "bcq"): ("a4249831b6b01634", "e8607480f9f3ca0f"),
    ("configs/iris/graph_reach.yaml", 2, "iris"): ("aa1367b4fa555970", "137624216c836a43"),
    ("configs/iris/graph_reach.yaml", 2, "iris_no_q"): ("8d1265b8eeec572d", "4c124e0cd5841441"),
    ("configs/iris/graph_reach.yaml", 2, "iris_no_goal_vae"): ("c2f9a8ba3bdec48c", "100d270be777ef7f"),
    ("configs/iris/graph_reach.yaml", 2, "bc_rnn"): ("eaf82039a124e37e", "8c7afaa3c6363cdd"),
    ("configs/iris/graph_reach.yaml", 2, "bc"): ("67ae5caadd8ffec2", "d6cbc02d5f8aa232"),
    ("configs/iris/graph_reach.yaml", 2, "bcq"): ("97b496a2a9a250cf", "3283548c68abc6d1"),
}


@pytest.mark.parametrize("case", list(SMALL_NETWORKS), ids=lambda c: f"{c[0].split('/')[-1]}:{c[2]}")
def test_small_task_configs_build_the_networks_they_built_before(case):
    """iris.yaml now has robomimic's actor MLP; the task files that merge over it pin `mlp: []`."""
    path, dim, algo = case
    cfg = load_config(algo, [path])
    torch.manual_seed(0)
    model = algo_class(algo)(algo=cfg["algo"], spec={"mode": "image", "keys": ["landmarks"], "dims": [dim]},
                             action_dim=7 if dim == 32 else 2, env_args={})
    sd = model.state_dict()
    keys = hashlib.sha256(";".join(f"{k}:{tuple(v.shape)}" for k, v in sd.items()).encode()).hexdigest()[:16]
    values = hashlib.sha256(b"".join(v.float().numpy().tobytes() for v in sd.values())).hexdigest()[:16]
    assert (keys, values) == SMALL_NETWORKS[case]


def test_iris_defaults_are_robomimic_s():
    """configs/iris/iris.yaml against robomimic 0.3.0's own IRIS config, where robomimic is installed."""
    pytest.importorskip("robomimic", reason='robomimic is an optional extra: pip install -e ".[robomimic]"')
    from robomimic.config import config_factory

    rm, ours = config_factory("iris"), load_config("iris")
    a, planner, value = ours["algo"], rm.algo.value_planner.planner, rm.algo.value_planner.value
    assert (ours["train"]["batch_size"], a["horizon"]) == (rm.train.batch_size, rm.train.seq_length) == (100, 10)
    assert a["horizon"] == planner.subgoal_horizon == rm.algo.actor.rnn.horizon
    actor = rm.algo.actor
    assert (a["actor"]["lstm_hidden"], a["actor"]["lstm_layers"], tuple(a["actor"]["mlp"])) == \
        (actor.rnn.hidden_dim, actor.rnn.num_layers, tuple(actor.actor_layer_dims)) == (400, 2, (1024, 1024))
    assert actor.rnn.rnn_type == "LSTM" and a["actor"]["lr"] == actor.optim_params.policy.learning_rate.initial
    vae = planner.vae
    assert tuple(a["goal"]["hidden"]) == tuple(vae.encoder_layer_dims) == tuple(vae.decoder_layer_dims) == (300, 400)
    assert (a["goal"]["latent_dim"], a["goal"]["beta"], a["goal"]["num_samples"]) == \
        (vae.latent_dim, vae.kl_weight, rm.algo.value_planner.num_samples)
    assert not vae.prior.learn and a["goal"]["lr"] == planner.optim_params.goal_network.learning_rate.initial
    assert tuple(a["critic"]["hidden"]) == tuple(value.critic.layer_dims) == (300, 400)
    c = a["critic"]
    assert (c["num"], c["ensemble_lambda"], c["gamma"], c["tau"], c["n_step"]) == \
        (value.critic.ensemble.n, value.critic.ensemble.weight, value.discount, value.target_tau, value.n_step)
    assert (c["target_action_samples"], c["value_action_samples"]) == \
        (value.critic.num_action_samples, value.critic.num_action_samples_rollout)
    assert c["lr"] == value.optim_params.critic.learning_rate.initial
    sampler = value.action_sampler.vae
    assert tuple(a["action_vae"]["hidden"]) == tuple(sampler.encoder_layer_dims) == tuple(sampler.decoder_layer_dims)
    assert a["action_vae"]["latent_dim"] is None and sampler.latent_dim == 2 * 7  # null = 2 x action dim
    assert a["action_vae"]["lr"] == value.optim_params.action_sampler.learning_rate.initial
    # The deliberate differences, documented beside them in iris.yaml:
    assert (a["action_vae"]["beta"], sampler.kl_weight) == (0.5, 1.0)
    assert not vae.decoder.reconstruction_sum_across_elements  # robomimic averages; the cVAEs here sum
