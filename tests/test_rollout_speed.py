"""The rollout speed levers change no result: the shipped Lift policy's lockstep episodes, with one
encoder call per step for the whole group, take the actions of a plain loop that renders and encodes
each environment on its own; the landmarks of a stacked batch are each frame's own; bf16 encoding
stays within half a pixel of fp32; an environment computing only the observations the policy reads
gives those the full one gives; and the evaluator's time breakdown covers its loop."""

from dataclasses import replace

import numpy as np
import pytest
import torch

from iris_common.precision import native_bf16
from iris_vision.algos import load_policy
from iris_vision.eval.config import EvalConfig
from iris_vision.eval.evaluate import evaluate
from iris_vision.eval.observer import Observer
from iris_vision.eval.rollout import PHASES, Runner

from conftest import ROOT

POLICY = ROOT / "results" / "policies" / "lift_image_proprio_iris.ckpt"
SEEDS = (1000, 1001)
HORIZON = 8


class Recorded:
    """The shipped policy, keeping each batch it is given and each action it returns."""

    def __init__(self, policy):
        self.policy, self.spec, self.batches, self.actions = policy, policy.spec, [], []

    def __getattr__(self, name):
        return getattr(self.policy, name)

    def select_action(self, obs):
        self.batches.append({k: v.copy() for k, v in obs.items()})
        self.actions.append(self.policy.select_action(obs))
        return self.actions[-1]


@pytest.fixture(scope="module")
def policy():
    torch.set_num_threads(1)
    return load_policy(POLICY)


def test_a_stacked_batch_encodes_to_each_frame_s_own_landmarks(policy):
    runner = Runner(lambda: policy, policy.env_args, EvalConfig(obs="image_proprio"), HORIZON)
    runner.ensure_envs(len(SEEDS))
    raw = [env.reset(seed=s) for env, s in zip(runner.envs, SEEDS)]
    for _ in range(3):  # off the initial pose, where the two instances' arms look alike
        raw = [env.step(np.array([0.3, -0.2 * k, 0.1, 0, 0, 0, -1.0]))[0] for k, env in enumerate(runner.envs)]
    obs, frames = runner.observer.observe(runner.envs, raw)
    alone = [runner.observer.observe([env], [r]) for env, r in zip(runner.envs, raw)]
    runner.close_envs()
    assert not np.array_equal(frames[0], frames[1])
    for j, (one, frame) in enumerate(alone):
        assert np.array_equal(frame[0], frames[j])  # rendering one env or several: the same pixels
        assert np.allclose(one["landmarks"][0], obs["landmarks"][j], atol=1e-5)
        for key in policy.spec.keys[1:]:  # the proprioception, as the step observation has it
            assert np.array_equal(one[key][0], obs[key][j])


def plain_loop(policy, observer: Observer, envs: list) -> list[np.ndarray]:
    """The episodes as a loop without the evaluator's machinery: per step and env, render, encode
    that one frame, take the proprioception from its step observation; one policy call for all."""
    raw = [env.reset(seed=s) for env, s in zip(envs, SEEDS)]
    torch.manual_seed(SEEDS[0])
    policy.reset()
    actions = []
    for _ in range(HORIZON):
        rows = [observer.assemble([r], observer.frames([env])) for env, r in zip(envs, raw)]
        actions.append(policy.select_action({k: np.concatenate([o[k] for o in rows]) for k in policy.spec.keys}))
        raw = [env.step(a)[0] for env, a in zip(envs, actions[-1])]
    return actions


def test_lockstep_rollout_takes_the_plain_loop_s_actions(policy):
    cfg = EvalConfig(episodes=len(SEEDS), seed=SEEDS[0], num_envs=len(SEEDS), workers=0, horizon=HORIZON,
                     obs="image_proprio", progress=False)
    recorded = Recorded(policy)
    ev = evaluate(lambda: recorded, cfg, policy.env_args)
    assert [e.length for e in ev.episodes] == [HORIZON] * len(SEEDS) and ev.metrics["errors"] == 0

    runner = Runner(lambda: policy, policy.env_args, cfg, HORIZON)
    runner.ensure_envs(len(SEEDS))
    expected = plain_loop(policy, runner.observer, runner.envs)
    runner.close_envs()
    # One frame or a stack, the encoder does the same arithmetic per frame (bitwise, on the CPUs
    # tried); the tolerance only spares a CPU whose kernels round otherwise by batch size.
    assert len(recorded.actions) == len(expected)
    for t, (a, b) in enumerate(zip(recorded.actions, expected)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-6, err_msg=f"step {t}")

    # The time breakdown: every phase of the loop, none negative, rendering and encoding seen
    assert set(ev.seconds) == set(PHASES) and min(ev.seconds.values()) >= 0
    assert ev.seconds["render"] > 0 and ev.seconds["read-back"] > 0 and ev.seconds["encode"] > 0
    assert ev.seconds["video"] == 0  # video=0: nothing recorded
    loop = sum(ev.seconds.values())
    assert 0.9 * max(e.wall_s for e in ev.episodes) <= loop <= max(e.wall_s for e in ev.episodes) + 0.5  # the loop's time


@pytest.mark.skipif(not native_bf16(), reason="no native bf16 on this CPU: bf16 evaluation is refused here (the last test)")
def test_bf16_encoding_keeps_the_landmarks_within_a_fraction_of_a_pixel(policy):
    cfg = EvalConfig(episodes=len(SEEDS), seed=SEEDS[0], num_envs=len(SEEDS), workers=0, horizon=2,
                     obs="image_proprio", progress=False)
    batches = {}
    for precision in ("32", "bf16"):
        recorded = Recorded(policy)
        evaluate(lambda r=recorded: r, replace(cfg, precision=precision), policy.env_args)
        batches[precision] = recorded.batches[0]  # the first step: the same states, whatever the actions
    fp32, bf16 = batches["32"], batches["bf16"]
    assert np.abs(bf16["landmarks"] - fp32["landmarks"]).max() < 0.5 * 2 / 128  # half a pixel of a 128 px frame
    assert not np.array_equal(bf16["landmarks"], fp32["landmarks"])  # the encoder did run in bf16
    for key in policy.spec.keys[1:]:
        assert np.array_equal(bf16[key], fp32[key])


@pytest.mark.parametrize("task", ["lift", "can"])
def test_an_env_computing_only_the_policy_s_observations_gives_the_same_ones(task):
    """Over resets (PickPlace turns its object's sensors back on at each) and steps; Can's object
    state holds the object-to-eef quaternion that another sensor writes into robosuite's cache."""
    from iris_vision.envs.robosuite_env import RobosuiteEnv, needed_observables
    from iris_vision.envs.robosuite_tasks import LOW_DIM_KEYS, PROPRIO_KEYS, make_env_args

    args = make_env_args(task)
    full = RobosuiteEnv(args)
    if task == "lift":  # a sensor's reads of other observables' cached values are followed
        assert needed_observables(full.env._observables, full.env._obs_cache, ["gripper_to_cube_pos"]) == \
            {"gripper_to_cube_pos", "cube_pos", "robot0_eef_pos"}
    for keys in (PROPRIO_KEYS, LOW_DIM_KEYS):
        lean = RobosuiteEnv(args, keys=keys)
        runs = []
        for env in (full, lean):
            obs = []
            for seed in (3, 4):
                obs.append(env.reset(seed=seed))
                obs += [env.step(np.array([0.5, -0.3, 0.2, 0, 0, 0, (-1) ** t]))[0] for t in range(6)]
            runs.append((obs, env.get_state()))
        (obs_full, state_full), (obs_lean, state_lean) = runs
        assert np.array_equal(state_full, state_lean)  # the physics does not depend on what is observed
        for a, b in zip(obs_full, obs_lean):
            assert set(keys) <= b.keys() and (task == "can" or len(b) < len(a))
            for k in keys:
                assert np.array_equal(a[k], b[k]), k
        lean.close()
    full.close()


@pytest.mark.skipif(native_bf16(), reason="this CPU runs bf16 natively, so bf16 evaluation is not refused here")
def test_bf16_evaluation_is_refused_on_a_cpu_without_native_bf16(policy):
    cfg = EvalConfig(episodes=1, workers=0, horizon=2, precision="bf16", progress=False)
    with pytest.raises(ValueError, match=r"no native bf16.*fix: --set precision=32"):
        evaluate(lambda: policy, cfg, policy.env_args)
