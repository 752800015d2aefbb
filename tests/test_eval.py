"""The evaluator: Table I formulas, live-rendered image rollouts with a real (tiny) landmark encoder
and IRIS policy, reproducibility, crashed workers, and the experiment report."""

import json
import os
import signal

import numpy as np
import pytest

import evaluate as evaluate_script
from iris_vision.envs.graph_reach import GOAL, make_env_args
from iris_vision.eval.evaluate import EvalConfig, evaluate, read_traces, write_outputs
from iris_vision.eval.metrics import EpisodeResult, episode_return, summarize


# --- metrics ------------------------------------------------------------------------------------
def test_task_return_formula_on_hand_made_episodes():
    assert episode_return(True, 622) == pytest.approx(0.999**622 / 0.001) == pytest.approx(536.70, abs=0.01)
    assert episode_return(False, 622) == 0.0
    # The paper's Lift row: 622 +- 192 steps -> 546. gamma^T is convex, so spread lengths average above gamma^622.
    m = summarize([EpisodeResult(0, 0, True, 430), EpisodeResult(1, 1, True, 814)])
    assert m["success_rate"] == 100.0 and m["mean_success_length"] == 622.0
    assert m["task_return"] == pytest.approx(546.7, abs=0.1)
    # Failures count in the success rate and the return (as 0) but not in the mean length; errors are counted.
    eps = [EpisodeResult(0, 0, True, 100), EpisodeResult(1, 1, False, 500), EpisodeResult(2, 2, True, 300),
           EpisodeResult(3, 3, False, 0, error="worker process died")]
    m = summarize(eps, wall_s=2.0)
    assert m["success_rate"] == 50.0 and m["mean_success_length"] == 200.0 and m["errors"] == 1
    assert m["task_return"] == pytest.approx((0.999**100 + 0.999**300) / 0.001 / 4)
    assert m["env_steps"] == 900 and m["env_steps_per_s"] == 450.0
    assert np.isnan(summarize([EpisodeResult(0, 0, False, 9)])["mean_success_length"])
    # A record that claims success but carries an error is not a success.
    assert summarize([EpisodeResult(0, 0, True, 5, error="x")])["success_rate"] == 0.0


# --- Graph Reach, with a scripted policy (a factory, so that spawned workers can build it) --------
class StraightToGoal:
    """Full speed towards the goal. With `crash_marker`, the first process to reach step 20 of an
    episode creates that file and kills itself (SIGKILL: no Python cleanup, as a segfault or the OOM killer)."""

    class spec:
        keys = ["agent_pos"]

    def __init__(self, crash_marker=None):
        self.crash_marker, self.calls = crash_marker, 0

    def reset(self):
        self.calls = 0

    def select_action(self, obs):
        self.calls += 1
        if self.crash_marker is not None and self.calls == 20:
            try:
                os.close(os.open(self.crash_marker, os.O_CREAT | os.O_EXCL))  # exactly one process wins
                os.kill(os.getpid(), signal.SIGKILL)
            except FileExistsError:
                pass
        d = GOAL - obs["agent_pos"]
        return d / np.abs(d).max(axis=1, keepdims=True)


def straight(crash_marker=None):
    return StraightToGoal(crash_marker)


def test_graph_reach_episodes_end_at_success_or_horizon(tmp_path):
    ev = evaluate(straight, EvalConfig(episodes=3, num_envs=2, workers=0, horizon=2000, progress=False), make_env_args())
    assert [e.seed for e in ev.episodes] == [1000, 1001, 1002] and all(e.success for e in ev.episodes)
    assert 1300 < ev.episodes[0].length < 1400  # (4 - 0.1) / 0.0029 steps
    assert ev.metrics["mean_success_length"] == ev.episodes[0].length
    short = evaluate(straight, EvalConfig(episodes=2, workers=0, horizon=100, progress=False), make_env_args())
    assert short.metrics["success_rate"] == 0.0 and all(e.length == 100 for e in short.episodes)
    write_outputs(ev, tmp_path)
    key, traces = read_traces(tmp_path / "traces.npz")
    assert key == "agent_pos" and traces[0].shape == (ev.episodes[0].length + 1, 2)
    assert np.linalg.norm(traces[0][-1] - GOAL) <= 0.1 and np.allclose(traces[0][0], [0, 2])


def test_a_killed_worker_is_an_error_not_a_success(tmp_path):
    from functools import partial

    cfg = EvalConfig(episodes=4, num_envs=1, workers=2, horizon=1500, progress=False)
    ev = evaluate(partial(straight, str(tmp_path / "crashed")), cfg, make_env_args())
    assert (tmp_path / "crashed").exists() and [e.seed for e in ev.episodes] == [1000, 1001, 1002, 1003]
    errors = [e for e in ev.episodes if e.error is not None]
    assert len(errors) == 1 and "died (exit code -9)" in errors[0].error and not errors[0].success
    assert all(e.success for e in ev.episodes if e.error is None)  # a replacement worker ran the rest
    assert ev.metrics["errors"] == 1 and ev.metrics["success_rate"] == 75.0
