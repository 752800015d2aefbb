"""The evaluator: Table I formulas, live-rendered image rollouts with a real (tiny) landmark encoder
and IRIS policy, reproducibility, crashed workers, and the experiment report."""

import json
import os
import signal
import time

import numpy as np
import pytest

from iris_vision.envs.graph_reach import GOAL, make_env_args
from iris_vision.eval.config import EvalConfig
from iris_vision.eval.evaluate import evaluate, read_traces, write_outputs
from iris_vision.eval.metrics import EpisodeResult, episode_return, summarize
from iris_vision.scripts import evaluate as evaluate_script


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
    """Full speed towards the goal. With `fault_marker`, the first process to reach step 20 of an
    episode creates that file and then `fault`s: "kill" (SIGKILL: no Python cleanup, as a segfault
    or the OOM killer) or "hang" (sleeps, as a deadlocked renderer)."""

    class spec:
        keys = ["agent_pos"]

    def __init__(self, fault_marker=None, fault="kill"):
        self.fault_marker, self.fault, self.calls = fault_marker, fault, 0

    def reset(self):
        self.calls = 0

    def select_action(self, obs):
        self.calls += 1
        if self.fault_marker is not None and self.calls == 20:
            try:
                os.close(os.open(self.fault_marker, os.O_CREAT | os.O_EXCL))  # exactly one process wins
                if self.fault == "kill":
                    os.kill(os.getpid(), signal.SIGKILL)
                time.sleep(3600)
            except FileExistsError:
                pass
        d = GOAL - obs["agent_pos"]
        return d / np.abs(d).max(axis=1, keepdims=True)


def straight(fault_marker=None, fault="kill"):
    return StraightToGoal(fault_marker, fault)


def test_graph_reach_episodes_end_at_success_or_horizon(tmp_path):
    ev = evaluate(straight, EvalConfig(episodes=3, num_envs=2, workers=0, horizon=2000, progress=False), make_env_args())
    assert [e.seed for e in ev.episodes] == [1000, 1001, 1002] and all(e.success for e in ev.episodes)
    assert len({e.length for e in ev.episodes}) == 1 and 1300 < ev.episodes[0].length < 1400  # (4 - 0.1) / 0.0029 steps
    assert ev.metrics["mean_success_length"] == ev.episodes[0].length
    short = evaluate(straight, EvalConfig(episodes=3, num_envs=3, workers=0, horizon=100, progress=False), make_env_args())
    assert short.metrics["success_rate"] == 0.0 and all(e.length == 100 for e in short.episodes)
    assert short.metrics["episodes"] == 3 and np.isnan(short.metrics["mean_success_length"])
    write_outputs(ev, tmp_path)
    key, traces = read_traces(tmp_path / "traces.npz")
    assert key == "agent_pos" and traces[0].shape == (ev.episodes[0].length + 1, 2)
    assert np.linalg.norm(traces[0][-1] - GOAL) <= 0.1 and np.allclose(traces[0][0], [0, 2])
    assert read_traces(tmp_path / "traces.npz", objects=True) == (None, {})  # Graph Reach has no object


def test_a_killed_worker_is_an_error_not_a_success(tmp_path):
    from functools import partial

    cfg = EvalConfig(episodes=4, num_envs=1, workers=2, horizon=1500, progress=False)
    ev = evaluate(partial(straight, str(tmp_path / "crashed")), cfg, make_env_args())
    assert (tmp_path / "crashed").exists() and [e.seed for e in ev.episodes] == [1000, 1001, 1002, 1003]
    errors = [e for e in ev.episodes if e.error is not None]
    assert len(errors) == 1 and "died (exit code -9)" in errors[0].error and not errors[0].success
    assert all(e.success for e in ev.episodes if e.error is None)  # a replacement worker ran the rest
    assert ev.metrics["errors"] == 1 and ev.metrics["success_rate"] == 75.0


def test_a_hung_worker_is_killed_and_its_episodes_are_errors(tmp_path):
    from functools import partial

    cfg = EvalConfig(episodes=3, num_envs=1, workers=1, horizon=1500, hang_timeout_s=3, progress=False)
    ev = evaluate(partial(straight, str(tmp_path / "hung"), "hang"), cfg, make_env_args())
    assert (tmp_path / "hung").exists() and [e.seed for e in ev.episodes] == [1000, 1001, 1002]
    assert "hung" in ev.episodes[0].error and not ev.episodes[0].success
    assert ev.episodes[1].success and ev.episodes[2].success  # a replacement worker ran the rest


# --- live image rollouts: a tiny landmark encoder and a tiny IRIS policy, trained here ----------
@pytest.fixture(scope="module")
def image_iris(rendered_lift_file, tmp_path_factory):
    """(policy checkpoint, landmark checkpoint): IRIS on landmarks of live-rendered 128x128 frames."""
    from iris_vision.scripts import pretrain_landmarks
    from iris_vision.training.run import train

    from iris_helpers import tiny_config

    d = tmp_path_factory.mktemp("image_iris")
    assert pretrain_landmarks.main(["--dataset", str(rendered_lift_file), "--out", str(d / "lm"), "--max-steps", "4", "--quiet",
                                    "--set", "data.batch_size=4", "data.valid_frames=8", "model.width=16",
                                    "trainer.val_every_steps=4", "trainer.checkpoint_every_steps=4",
                                    "trainer.accelerator=cpu"]) == 0
    train(tiny_config("iris", max_steps=3), rendered_lift_file, d / "iris", obs_mode="image",
          landmark_ckpt=d / "lm" / "landmarks.ckpt", progress=False)
    return d / "iris" / "policy.ckpt", d / "lm" / "landmarks.ckpt"


def test_image_rollout_renders_encodes_and_records(image_iris, rendered_lift_file, tmp_path):
    import imageio.v2 as imageio
    import torch

    from iris_vision.algos import load_policy
    from iris_vision.envs.robosuite_env import RobosuiteEnv
    from iris_vision.eval.observer import current_goal
    from iris_vision.render.renderer import RenderSpec
    from landmark.encoder import LandmarkEncoder

    ckpt, lm = image_iris
    # train() was given a Path; the checkpoint keeps a str, so a weights-only (no pickled classes) load reads it
    assert torch.load(ckpt, weights_only=True)["hyper_parameters"]["spec"]["landmark_ckpt"] == str(lm)
    cfg = EvalConfig(episodes=2, num_envs=2, workers=0, horizon=6, video=1, out=str(tmp_path), progress=False)
    ev = evaluate(str(ckpt), cfg)
    assert [e.length for e in ev.episodes] == [6, 6] and ev.metrics["errors"] == 0
    with imageio.get_reader(tmp_path / "videos" / "episode_000.mp4") as r:
        frames = [f for f in r]
    assert len(frames) == 7 and frames[0].shape == (256, 256, 3)  # 6 steps + the final state, upscaled x2
    assert not (tmp_path / "videos" / "episode_001.mp4").exists()
    write_outputs(ev, tmp_path)
    assert (tmp_path / "contact_sheet.png").exists()

    # The same episode by hand: render -> the checkpoint's encoder -> the policy, step by step.
    policy, encoder = load_policy(ckpt), LandmarkEncoder.load(lm)
    import h5py

    from iris_vision.eval.observer import Observer

    with h5py.File(rendered_lift_file, "r") as f:
        made = RenderSpec(**json.loads(f["data"].attrs["render_spec"]))
    assert Observer(policy, EvalConfig()).render == made  # live frames as the training frames were made
    assert Observer(policy, EvalConfig(fast_render=False)).render.fast is False
    env = RobosuiteEnv(policy.env_args, render=RenderSpec(camera=encoder.camera, size=encoder.image_size))
    raw = [env.reset(seed=1000)]
    torch.manual_seed(1000)
    policy.reset()
    for _ in range(6):
        obs = {"landmarks": np.repeat(encoder(env.render()[None]).numpy(), 2, 0)}  # the evaluator's batch of two
        raw.append(env.step(policy.select_action(obs)[0])[0])
        assert current_goal(policy).shape == (2, 32)  # IRIS holds a goal in landmark space
    env.close()
    by_hand = np.stack([o["robot0_eef_pos"] for o in raw]).astype(np.float32)
    assert ev.trace_key == "robot0_eef_pos" and np.allclose(ev.traces[0], by_hand, atol=1e-5)
    cube = np.stack([o["cube_pos"] for o in raw]).astype(np.float32)
    assert ev.object_key == "cube_pos" and np.allclose(ev.object_traces[0], cube, atol=1e-5)  # the object's path beside it


def test_image_proprio_rollout_adds_the_robot_state_to_live_landmarks(image_iris, rendered_lift_file, tmp_path):
    from iris_vision.algos import load_policy
    from iris_vision.envs.robosuite_env import RobosuiteEnv
    from iris_vision.envs.robosuite_tasks import PROPRIO_KEYS
    from iris_vision.eval.config import EvaluationError
    from iris_vision.eval.observer import Observer
    from iris_vision.training.run import train

    from iris_helpers import tiny_config

    _, lm = image_iris
    train(tiny_config("iris", max_steps=3), rendered_lift_file, tmp_path / "run", obs_mode="image_proprio", landmark_ckpt=lm,
          progress=False)
    ckpt = tmp_path / "run" / "policy.ckpt"
    ev = evaluate(str(ckpt), EvalConfig(episodes=1, num_envs=1, workers=0, horizon=4, video=1, out=str(tmp_path / "eval"),
                                        obs="image_proprio", progress=False))
    assert [e.length for e in ev.episodes] == [4] and ev.metrics["errors"] == 0
    assert (tmp_path / "eval" / "videos" / "episode_000.mp4").exists()  # goal marks: the landmark part of a 41-D goal

    # What the policy is fed: live landmarks, then the simulator's proprioception, in the checkpoint's key order.
    policy = load_policy(ckpt)
    observer = Observer(policy, EvalConfig())
    env = RobosuiteEnv(policy.env_args, render=observer.render)
    raw = env.reset(seed=1000)
    obs, frames = observer.observe([env], [raw])
    env.close()
    assert policy.spec.keys == ["landmarks", *PROPRIO_KEYS] and set(obs) == set(policy.spec.keys)
    x = policy.flat_obs(obs).numpy()
    assert x.shape == (1, 41) and np.allclose(x[0, :32], policy.encoder(frames).numpy())
    assert np.allclose(x[0, 32:], np.concatenate([raw[k] for k in PROPRIO_KEYS]))
    with pytest.raises(EvaluationError, match=r"trained with --obs image_proprio .*cannot be evaluated with --obs image;"):
        evaluate(str(ckpt), EvalConfig(episodes=1, workers=0, horizon=2, obs="image", progress=False))


def test_image_relative_policy_sees_each_landmark_from_the_gripper_as_trained(image_iris, rendered_lift_file, tmp_path):
    import h5py
    import mujoco

    from iris_vision.algos import load_policy
    from iris_vision.data.sequence import DataConfig, SequenceDataModule
    from iris_vision.envs.robosuite_env import RobosuiteEnv
    from iris_vision.envs.robosuite_tasks import PROPRIO_KEYS
    from iris_vision.eval.observer import Observer
    from iris_vision.render.cameras import project, with_camera
    from iris_vision.training.run import train

    from iris_helpers import tiny_config

    _, lm = image_iris
    train(tiny_config("iris", max_steps=3), rendered_lift_file, tmp_path / "run", obs_mode="image_relative", landmark_ckpt=lm,
          progress=False)
    ckpt = tmp_path / "run" / "policy.ckpt"
    ev = evaluate(str(ckpt), EvalConfig(episodes=1, num_envs=1, workers=0, horizon=4, out=str(tmp_path / "eval"),
                                        obs="image_relative", progress=False))
    assert [e.length for e in ev.episodes] == [4] and ev.metrics["errors"] == 0

    # Live: landmarks minus the eef's image position (the renderer's own projection), then proprioception.
    policy = load_policy(ckpt)
    assert policy.spec.keys == ["landmarks", "landmarks_to_eef", *PROPRIO_KEYS] and policy.spec.dim == 73
    observer = Observer(policy, EvalConfig())
    env = RobosuiteEnv(policy.env_args, render=observer.render)
    raw = env.reset(seed=1000)
    obs, frames = observer.observe([env], [raw])
    x = policy.flat_obs(obs).numpy()[0]
    camera, size = policy.encoder.camera, policy.encoder.image_size
    model = mujoco.MjModel.from_xml_string(with_camera(env.model_xml(), policy.env_args["env_name"], camera))
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)
    eef_xy = project(model, data, camera, raw["robot0_eef_pos"], size)[0] * 2 / size - 1  # pixels -> -1..1
    env.close()
    landmarks = policy.encoder(frames).numpy()[0]
    assert np.allclose(x[:32], landmarks) and np.allclose(x[32:64], (landmarks.reshape(16, 2) - eef_xy).ravel(), atol=1e-5)
    assert np.allclose(x[64:], np.concatenate([raw[k] for k in PROPRIO_KEYS]))

    # Training computed the same columns from the file's frames and eef positions.
    dm = SequenceDataModule(DataConfig(path=str(rendered_lift_file), obs_mode="image_relative", filter_key=None,
                                       landmark_ckpt=str(lm)),
                            encoder=policy.encoder)
    with h5py.File(rendered_lift_file, "r") as f:
        eef = f["data/demo_0/obs/robot0_eef_pos"][2]
    row = dm.seq.obs[2].numpy()
    assert np.allclose(row[32:64], (row[:32].reshape(16, 2) - (np.r_[eef, 1] @ np.asarray(dm.spec.projection).T)[:2]
                                    / (np.r_[eef, 1] @ np.asarray(dm.spec.projection).T)[2]).ravel(), atol=1e-5)


def test_cube_yaw_to_eef_is_the_yaw_difference_mod_90_degrees_from_the_two_quaternions():
    import robosuite.utils.transform_utils as T

    from iris_vision.data.observations import cube_yaw_to_eef

    def turned(yaw_deg, base=(0.0, 0.0, 0.0, 1.0)):  # a yaw about world z, after `base` (xyzw)
        return T.quat_multiply(T.axisangle2quat(np.array([0.0, 0.0, np.radians(yaw_deg)])), np.asarray(base))

    down = T.axisangle2quat(np.array([np.pi, 0.0, 0.0]))  # the gripper pointing at the table, as robosuite's Panda
    gripper = np.stack([turned(30, down)] * 4)
    cube = np.stack([turned(a) for a in (30, 120, -60, 52.5)])  # square to the fingers three ways, then 22.5 deg off
    assert np.allclose(cube_yaw_to_eef(cube, gripper), [[0, 1], [0, 1], [0, 1], [1, 0]], atol=1e-6)


def test_a_low_dim_policy_derives_the_cube_yaw_live_as_in_training(random_lift_file, tmp_path):
    import h5py

    from iris_vision.algos import load_policy
    from iris_vision.data.observations import CUBE_YAW_KEY, cube_yaw_to_eef
    from iris_vision.data.robomimic_hdf5 import DatasetError
    from iris_vision.data.sequence import DataConfig, SequenceDataModule
    from iris_vision.envs.robosuite_env import RobosuiteEnv
    from iris_vision.eval.observer import Observer
    from iris_vision.training.run import train

    from iris_helpers import tiny_config, write_lines

    cfg = tiny_config("bc_rnn", max_steps=2)
    keys = ["robot0_eef_pos", "cube_pos", CUBE_YAW_KEY]
    cfg["data"]["obs_keys"] = keys
    train(cfg, random_lift_file, tmp_path / "run", progress=False)
    ckpt = tmp_path / "run" / "policy.ckpt"
    policy = load_policy(ckpt)
    assert policy.spec.keys == keys and policy.spec.dims == [3, 3, 2]
    ev = evaluate(str(ckpt), EvalConfig(episodes=1, num_envs=1, workers=0, horizon=3, progress=False))
    assert [e.length for e in ev.episodes] == [3] and ev.metrics["errors"] == 0

    # Live: read from the simulator's quaternions (the step observation holds no such key)
    observer = Observer(policy, EvalConfig())
    env = RobosuiteEnv(policy.env_args)
    raw = env.reset(seed=1000)
    x = policy.flat_obs(observer.observe([env], [raw])[0]).numpy()[0]
    env.close()
    assert CUBE_YAW_KEY not in raw
    assert np.allclose(x[6:], cube_yaw_to_eef(raw["cube_quat"][None], raw["robot0_eef_quat"][None])[0], atol=1e-6)
    # Training: from the file's quaternions, row by row
    dm = SequenceDataModule(DataConfig(path=str(random_lift_file), obs_keys=keys, filter_key=None))
    with h5py.File(random_lift_file, "r") as f:
        obs = f["data/demo_0/obs"]
        want = cube_yaw_to_eef(obs["cube_quat"][()], obs["robot0_eef_quat"][()])
    assert np.allclose(dm.seq.obs[:len(want), 6:].numpy(), want, atol=1e-6)
    with pytest.raises(DatasetError, match=r"has no observation 'cube_quat'"):
        SequenceDataModule(DataConfig(path=str(write_lines(tmp_path / "l.hdf5")), obs_keys=[CUBE_YAW_KEY]))


def test_goal_trace_shows_the_proposals_and_the_value_pick_of_each_replanning(image_iris, rendered_lift_file, tmp_path, capsys):
    import torch

    from iris_vision.algos import load_policy
    from iris_vision.eval.goal_trace import trace_goals
    from iris_vision.scripts import trace_goals as trace_script
    from iris_vision.training.run import train

    from iris_helpers import tiny_config

    image_ckpt, lm = image_iris
    train(tiny_config("iris", max_steps=3), rendered_lift_file, tmp_path / "run", obs_mode="image_proprio", landmark_ckpt=lm,
          progress=False)
    policy = load_policy(tmp_path / "run" / "policy.ckpt")
    T, m = policy.cfg["horizon"], policy.cfg["goal"]["num_samples"]
    rows = trace_goals(policy, seed=1000, steps=T + 1)
    assert [r.step for r in rows] == [0, T]  # one row per re-planning
    candidates, values = policy.last_proposal
    assert candidates.shape == (1, m, policy.spec.dim) and values.shape == (1, m)
    # the held goal is the candidate of highest value
    assert torch.allclose(policy.current_goal(), candidates[0, values[0].argmax()] * policy.obs_std + policy.obs_mean)
    assert all(-1 <= r.proposed_cos <= 1 and -1 <= r.chosen_cos <= 1 and r.value_held >= r.value_mean for r in rows)
    assert rows[-1].value_held == pytest.approx(float(values.max()))
    assert trace_script.main(["--ckpt", str(tmp_path / "run" / "policy.ckpt"), "--steps", "3"]) == 0
    assert "| 0 |" in capsys.readouterr().out
    # an --obs image policy observes no end effector: its goals cannot be traced against the object
    assert trace_script.main(["--ckpt", str(image_ckpt), "--steps", "3"]) == 2
    assert "does not observe robot0_eef_pos" in capsys.readouterr().err
    # evaluate.py's goal_samples: M goals proposed per re-plan, and a bad M refused in one line
    trace_goals(policy, seed=1000, steps=1, cfg=EvalConfig(goal_samples=2))
    assert policy.last_proposal[0].shape == (1, 2, policy.spec.dim)
    assert trace_script.main(["--ckpt", str(tmp_path / "run" / "policy.ckpt"), "--steps", "3", "--set", "goal_samples=2"]) == 0
    assert trace_script.main(["--ckpt", str(tmp_path / "run" / "policy.ckpt"), "--steps", "3", "--set", "goal_samples=0"]) == 2
    assert "goal_samples 0: must be a whole number, at least 1" in capsys.readouterr().err


def test_grasp_spots_measure_where_the_gripper_went_down_against_the_resting_object(image_iris, tmp_path, capsys):
    from iris_vision.eval.grasp_spots import GRASP_HEIGHT, grasp_spot, object_fate, object_starts
    from iris_vision.scripts import grasp_spots as grasp_script

    start = np.array([0.0, 0.0, 0.83])
    above = np.array([[0.0, 0.0, 1.0], [0.02, 0.0, 0.95]])
    down = np.array([[0.05, 0.03, 0.90], [0.03, 0.02, 0.85], [0.03, 0.04, start[2] + GRASP_HEIGHT + 0.01]])
    distance, offset = grasp_spot(np.concatenate([above, down]), start)
    assert distance == pytest.approx(np.hypot(0.03, 0.02)) and offset == pytest.approx([0.03, 0.02])  # only the low steps count
    assert grasp_spot(above, start)[0] == float("inf")  # never low enough to grasp
    rest = np.stack([start, start + [0.005, 0, 0]])  # nudged half a centimetre
    assert object_fate(rest, start) == "in place"
    assert object_fate(np.concatenate([rest, [start + [0.03, 0, 0]]]), start) == "pushed"
    assert object_fate(np.concatenate([rest, [start + [0.03, 0, -0.016]]]), start) == "tipped"  # on its side, wherever it rolled
    assert object_fate(np.concatenate([rest, [start + [0, 0, 0.06], start + [0.1, 0, -0.016]]]), start) == "lifted"  # dropped

    # An evaluation directory as evaluate.py writes it, its traces then replaced by hand-made descents near
    # the instances' real resting spots (the task's reset with each seed)
    ckpt, _ = image_iris
    out = tmp_path / "eval"
    assert evaluate_script.main(["--ckpt", str(ckpt), "--episodes", "2", "--horizon", "2", "--workers", "0",
                                 "--out", str(out), "--quiet"]) == 0
    from iris_vision.algos import load_policy

    starts = object_starts(load_policy(ckpt).env_args, [1000, 1001])
    assert not np.allclose(starts[1000], starts[1001])  # each instance places the cube anew
    key, _ = read_traces(out / "traces.npz")
    obj_key, paths = read_traces(out / "traces.npz", objects=True)
    assert obj_key == "cube_pos" and np.allclose(paths[1][0], starts[1001], atol=1e-5)  # each path starts at rest
    descents = {"key": np.array(key),
                "ep_0": np.stack([starts[1000] + [0, 0, 0.2], starts[1000] + [0.004, 0, 0.01]]),  # 0.4 cm off
                "ep_1": np.stack([starts[1001] + [0, 0, 0.2], starts[1001] + [0.03, 0, 0.01]])}   # 3 cm off
    np.savez_compressed(out / "traces.npz", **descents)  # as evaluations wrote them before object paths were kept
    capsys.readouterr()
    row = f"| {out} | 2 | 0 | 50% | 50% | 100% | 0% | 3.0/0.0 | 1.7 ± 1.3 / 0.0 ± 0.0 |"  # offsets 0.4 and 3 cm in x
    assert grasp_script.main([str(out)]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == f"{row} – | – |"
    np.savez_compressed(out / "traces.npz", **descents, object=np.array(obj_key),
                        object_0=np.stack([starts[1000], starts[1000] + [0, 0, 0.06]]),  # lifted 6 cm
                        object_1=np.stack([starts[1001], starts[1001] + [0.02, 0, 0.04]]))  # 4 cm up, 2 cm across
    assert grasp_script.main([str(out)]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == f"{row} 50% | 0 / 1 / 0 |"  # both failed: one lifted, one pushed
    assert grasp_script.main([str(tmp_path)]) == 2  # no evaluation there
    assert "no metrics.json" in capsys.readouterr().err


def test_goal_samples_sets_how_many_goals_iris_picks_among_when_acting(image_iris, lines_policy, tmp_path, capsys):
    import torch
    import yaml

    from iris_vision.algos import load_policy
    from iris_vision.eval.config import EvaluationError
    from iris_vision.eval.observer import with_goal_samples

    ckpt, _ = image_iris
    policy = with_goal_samples(load_policy(ckpt), 3)
    policy.reset()
    policy.select_action({"landmarks": np.zeros((2, 32), np.float32)})
    candidates, values = policy.last_proposal
    assert candidates.shape[:2] == (2, 3) and values.shape == (2, 3)
    assert torch.equal(candidates[torch.arange(2), values.argmax(1)], policy._goal)  # the value picks among the 3
    out = tmp_path / "eval"
    assert evaluate_script.main(["--ckpt", str(ckpt), "--episodes", "1", "--horizon", "2", "--workers", "1", "--quiet",
                                 "--set", "goal_samples=3", "--out", str(out)]) == 0  # in a worker process too
    assert yaml.safe_load((out / "eval_config.yaml").read_text())["goal_samples"] == 3
    with pytest.raises(EvaluationError, match="only IRIS with its value"):
        with_goal_samples(load_policy(lines_policy), 3)  # BC proposes no goals
    with pytest.raises(EvaluationError, match="at least 1"):
        with_goal_samples(load_policy(ckpt), 0)
    assert evaluate_script.main(["--ckpt", str(lines_policy), "--episodes", "1", "--set", "goal_samples=3",
                                 "--out", str(tmp_path / "bc")]) == 2
    assert "fix: leave goal_samples at null" in capsys.readouterr().err


def test_a_checkpoint_evaluated_in_another_observation_mode_is_a_clear_error(image_iris, tmp_path, capsys):
    from iris_vision.eval.config import EvaluationError

    ckpt, _ = image_iris
    with pytest.raises(EvaluationError, match=r"trained with --obs image \(it observes \['landmarks'\]\) and cannot be "
                                              r"evaluated with --obs image_proprio"):
        evaluate(str(ckpt), EvalConfig(episodes=1, workers=0, horizon=2, obs="image_proprio", progress=False))
    assert evaluate_script.main(["--ckpt", str(ckpt), "--obs", "low_dim", "--episodes", "1", "--horizon", "2", "--workers", "0",
                                 "--out", str(tmp_path / "eval"), "--quiet"]) == 2
    assert "cannot be evaluated with --obs low_dim" in capsys.readouterr().err
    assert not (tmp_path / "eval" / "metrics.json").exists()


def test_same_seed_same_results_in_process_or_in_a_worker(image_iris):
    ckpt, _ = image_iris
    runs = [evaluate(str(ckpt), EvalConfig(episodes=3, num_envs=2, workers=w, horizon=5, seed=s, progress=False))
            for w, s in ((0, 7), (1, 7), (0, 8))]  # in this process, in a spawned worker
    assert [(e.seed, e.success, e.length) for e in runs[0].episodes] == [(e.seed, e.success, e.length) for e in runs[1].episodes]
    for i in range(3):
        assert np.array_equal(runs[0].traces[i], runs[1].traces[i])  # the very same states, step by step
    assert not np.allclose(runs[0].traces[0], runs[2].traces[0])  # another seed, another instance
    assert {k: runs[0].metrics[k] for k in ("success_rate", "task_return", "env_steps")} == \
        {k: runs[1].metrics[k] for k in ("success_rate", "task_return", "env_steps")}


def test_evaluate_script_writes_metrics(image_iris, rendered_lift_file, tmp_path, capsys):
    ckpt, _ = image_iris
    out = tmp_path / "eval"
    assert evaluate_script.main(["--ckpt", str(ckpt), "--episodes", "2", "--horizon", "3", "--workers", "0",
                                 "--out", str(out), "--quiet"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert {"success_rate", "mean_success_length", "task_return", "episodes", "per_episode", "env_steps_per_s"} <= set(m)
    assert m["episodes"] == 2 and len(m["per_episode"]) == 2 and m["mean_success_length"] is None  # NaN -> null
    assert "success 0.0%" in capsys.readouterr().out and (out / "eval_config.yaml").exists()
    # Several checkpoints: one directory each under --out, then one table with the demonstrations' row.
    last = ckpt.parent / "checkpoints" / "last.ckpt"
    assert evaluate_script.main(["--ckpt", str(ckpt), "--ckpt", str(last), "--episodes", "1", "--horizon", "2", "--workers", "0",
                                 "--out", str(tmp_path / "both"), "--dataset", str(rendered_lift_file), "--quiet"]) == 0
    assert json.loads((tmp_path / "both" / "iris_policy" / "metrics.json").read_text())["episodes"] == 1
    assert json.loads((tmp_path / "both" / "checkpoints_last" / "metrics.json").read_text())["checkpoint"] == str(last)
    table = [line for line in capsys.readouterr().out.splitlines() if line.startswith("|")]
    assert len(table) == 5 and str(last) in table[3] and table[4].startswith("| dataset (")
    assert evaluate_script.main(["--ckpt", str(tmp_path / "missing.ckpt"), "--out", str(out)]) == 2
    assert evaluate_script.main(["--ckpt", str(ckpt), "--set", "episode=3", "--out", str(out)]) == 2


# --- experiments and reports ---------------------------------------------------------------------
def test_experiment_trains_keeps_the_best_and_reports(tmp_path):
    import yaml

    from iris_vision.scripts import make_report, run_experiment

    from iris_helpers import write_lines

    data = write_lines(tmp_path / "lines.hdf5", lengths=(30, 25, 3))
    cfg = {"name": "tiny", "dataset": str(data), "algos": ["bc"], "seeds": [0, 1], "subsets": ["train"],
           "train_overrides": ["train.max_steps=10", "train.ckpt_every=5", "train.batch_size=16", "train.log_every=5",
                               "train.precision=32-true", "algo.actor.hidden=[16]"],
           "eval_every": 5, "select": "best", "train_eval": {"episodes": 2, "horizon": 30, "workers": 0},
           "final_eval": {"episodes": 3, "horizon": 30, "workers": 0}, "algo_eval": {"bc": {"num_envs": 2}}}
    (tmp_path / "exp.yaml").write_text(yaml.safe_dump(cfg))
    out = tmp_path / "run"
    argv = ["--config", str(tmp_path / "exp.yaml"), "--out", str(out), "--quiet"]
    assert run_experiment.main(argv) == 0
    for seed in (0, 1):
        run = out / "train" / "bc" / f"seed_{seed}"
        assert (run / "eval" / "best.ckpt").exists() and (run / "eval" / "step_5.eval" / "metrics.json").exists()
        final = json.loads((run / "final" / "metrics.json").read_text())
        assert final["checkpoint"].endswith("eval/best.ckpt") and final["episodes"] == 3
        assert final["select"] == "best" and final["checkpoint_step"] in (5, 10) and final["horizon"] == 30
        # the selection rollouts ran on their own instances (5000 + i), the test on 1000 + i
        assert [e["seed"] for e in final["per_episode"]] == [1000, 1001, 1002]
        selection = json.loads((run / "eval" / "step_5.eval" / "metrics.json").read_text())
        assert {e["seed"] for e in selection["per_episode"]} == {5000, 5001}
    mtime = (out / "train" / "bc" / "seed_0" / "final" / "metrics.json").stat().st_mtime
    assert run_experiment.main(argv) == 0  # rerun: everything finished is skipped
    assert (out / "train" / "bc" / "seed_0" / "final" / "metrics.json").stat().st_mtime == mtime
    assert run_experiment.main(argv + ["--set", "seeds=[5]"]) == 2  # another experiment in the same directory
    assert make_report.main([str(out)]) == 0
    report = (out / "report.md").read_text()
    assert "| bc |" in report and "| 2 |" in report and "dataset (3 demos)" in report and (out / "learning_curves.png").exists()
    assert ("tested with the best of its checkpoints saved every 5 steps, scored by a training-time evaluation on 2 episodes "
            "(seeds 5000–5001)") in report
    assert "Test: 3 fixed instances (seeds 1000–1002), horizon 30 steps" in report
    assert "Evaluated with, per algorithm, bc: num_envs 2." in report
    saved = yaml.safe_load((out / "experiment.yaml").read_text())
    assert saved.pop("algo_eval") == {"bc": {"num_envs": 2}}
    (out / "experiment.yaml").write_text(yaml.safe_dump(saved))  # as saved before algo_eval existed: resumes
    assert run_experiment.main(argv + ["--set", "algo_eval={}"]) == 0


def test_experiment_protocol_refuses_leaks_and_ambiguous_rules(tmp_path):
    import yaml

    from iris_vision.experiment.runner import TRAIN_EVAL_SEED, load_experiment, selected_checkpoint
    from iris_vision.scripts import run_experiment

    base = {"name": "p", "dataset": "d.hdf5", "algos": ["bc"], "seeds": [0], "subsets": ["train"], "eval_every": 5,
            "select": "best", "train_eval": {"episodes": 10}, "final_eval": {"episodes": 50, "seed": 1000}}
    path = tmp_path / "exp.yaml"
    path.write_text(yaml.safe_dump(base))
    assert load_experiment(path)["train_eval"]["seed"] == TRAIN_EVAL_SEED == 5000  # the default: far from the test's
    # lift_lowdim's old protocol: selection on 1000-1009, inside the test's 1000-1049
    with pytest.raises(ValueError, match=r"seeds 1000\.\.1009 \(train_eval\) overlap the test seeds 1000\.\.1049 .*seed to 1050"):
        load_experiment(path, ["train_eval.seed=1000"])
    with pytest.raises(ValueError, match="overlap"):
        load_experiment(path, ["train_eval.seed=991"])  # 991..1000: one shared instance is one too many
    assert load_experiment(path, ["train_eval.seed=990"])["train_eval"]["seed"] == 990  # 990..999: disjoint
    assert load_experiment(path, ["train_eval.seed=1050"])["train_eval"]["seed"] == 1050
    assert load_experiment(path, ["train_eval={episodes: 3}"])["train_eval"]["seed"] == 5000  # a whole section keeps it
    with pytest.raises(ValueError, match="select: best picks among the training-time evaluations, but eval_every is 0"):
        load_experiment(path, ["eval_every=0"])
    with pytest.raises(ValueError, match="not a selection rule"):
        load_experiment(path, ["select=last"])
    assert load_experiment(path, ["eval_every=0", "select=final", "train_eval.seed=1000"])  # no selection: nothing leaks
    with pytest.raises(ValueError, match="train_eval.horizon 400 differs from final_eval.horizon 500"):
        load_experiment(path, ["train_eval={episodes: 10, horizon: 400}", "final_eval={episodes: 50, horizon: 500}"])
    # select: best with no training-time evaluation (eval_every > max_steps) is an error, not the final checkpoint
    with pytest.raises(FileNotFoundError, match="select: best, but this run has no training-time evaluation"):
        selected_checkpoint(load_experiment(path), tmp_path / "run")
    assert selected_checkpoint(load_experiment(path, ["select=final"]), tmp_path / "run") == tmp_path / "run" / "policy.ckpt"
    # the script refuses before training anything
    out = tmp_path / "out"
    assert run_experiment.main(["--config", str(path), "--out", str(out), "--set", "train_eval.seed=1000", "--quiet"]) == 2
    assert not out.exists()


def _fake_run(root, subset, algo, seed, successes, lengths, curve=(), step=None):
    """A finished run directory with hand-made episodes (and training-time scores at `curve` steps),
    recording what run_one records: the rule, the tested checkpoint's step, the horizon."""
    from iris_vision.eval.evaluate import Evaluation

    eps = [EpisodeResult(i, 1000 + i, bool(ok), n) for i, (ok, n) in enumerate(zip(successes, lengths))]
    traces = {i: np.stack([np.linspace(0, 4, 50), 2 + 0.3 * np.sin(np.linspace(0, 3, 50) + i)], 1) for i in range(len(eps))}
    run = root / subset / algo / f"seed_{seed}"
    info = {"select": "best", "checkpoint": str(run / "eval" / "best.ckpt"), "checkpoint_step": step, "horizon": 400}
    write_outputs(Evaluation(summarize(eps), eps, traces, {}, "agent_pos"), run / "final", info)
    for step, sr in curve:
        (run / "eval" / f"step_{step}.eval").mkdir(parents=True)
        (run / "eval" / f"step_{step}.eval" / "metrics.json").write_text(json.dumps({"success_rate": sr}))


def test_report_on_a_synthetic_run_directory(tmp_path):
    import yaml

    from iris_vision.scripts import make_report

    from iris_helpers import write_lines

    data = write_lines(tmp_path / "lines.hdf5", lengths=(30, 25, 3))
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "experiment.yaml").write_text(yaml.safe_dump(
        {"name": "synthetic", "dataset": str(data), "algos": ["iris", "bc"], "seeds": [0, 1], "subsets": ["train", "best_10"],
         "eval_every": 10, "select": "best", "train_eval": {"episodes": 2, "seed": 5000}, "final_eval": {"episodes": 4},
         "algo_eval": {"iris": {"goal_samples": 10}, "bcq": {"num_envs": 2}}}))  # bcq's: a table's other model, not run
    root = tmp_path / "run"
    _fake_run(root, "train", "iris", 0, [1, 1, 1, 0], [100, 200, 300, 9], curve=[(10, 25.0), (20, 75.0)], step=20)
    _fake_run(root, "train", "iris", 1, [1, 1, 0, 0], [100, 300, 9, 9], curve=[(10, 50.0), (20, 50.0)], step=10)
    _fake_run(root, "train", "bc", 0, [0, 0, 0, 0], [9, 9, 9, 9], step=20)
    _fake_run(root, "best_10", "iris", 0, [1, 0, 0, 0], [50, 9, 9, 9])
    (root / "train" / "bc" / "seed_1").mkdir(parents=True)  # started, not finished
    (root / "train" / "bc" / "seed_1.lock").touch()  # and running: the report is read meanwhile
    assert make_report.main([str(root)]) == 0
    report = (root / "report.md").read_text()
    # iris: 75 % and 50 % -> 62.5 +- 12.5; lengths 200 and 200; bc never succeeds (no length).
    assert "| iris | 62.5 ± 12.5 | 200 ± 0 |" in report and "| bc | 0.0 | – | 0.0 | 1 |" in report
    r0 = (0.999**100 + 0.999**200 + 0.999**300) / 0.001 / 4
    r1 = (0.999**100 + 0.999**300) / 0.001 / 4
    assert f"{(r0 + r1) / 2:.1f} ± {abs(r0 - r1) / 2:.1f}" in report
    assert "| dataset (3 demos) | 100 | 19 ± 12 |" in report  # lengths 30, 25, 3
    assert "best 10 %" in report and "| iris | 62.5 ± 12.5 | 25.0 |" in report
    assert "Unfinished runs (not in the tables): train/bc/seed_1" in report
    # the caption states the one selection rule, the instances it and the test used, and the horizon
    assert ("Selection rule, the same for every row: each run is tested with the best of its checkpoints saved every 10 steps, "
            "scored by a training-time evaluation on 2 episodes (seeds 5000–5001). Test: 4 fixed instances (seeds 1000–1003), "
            "horizon 400 steps") in report
    assert "Tested checkpoints (gradient step per seed): iris: 20, 10 (seeds 0, 1); bc: 20 (seed 0)." in report
    assert "Evaluated with, per algorithm, iris: goal_samples 10." in report  # of the algorithms run only
    assert "![dataset size](dataset_size.png)" in report
    for png in ("learning_curves.png", "graph_reach_paths.png", "dataset_size.png"):
        assert (root / png).stat().st_size > 10_000
    assert make_report.main([str(tmp_path / "nothing")]) == 2


# --- interruptions and errors in real processes --------------------------------------------------
@pytest.fixture(scope="module")
def lines_policy(tmp_path_factory):
    """A tiny BC policy for Graph Reach (trained on write_lines data), which never reaches the goal."""
    from iris_vision.training.run import train

    from iris_helpers import tiny_config, write_lines

    d = tmp_path_factory.mktemp("lines_policy")
    train(tiny_config("bc", max_steps=2), write_lines(d / "lines.hdf5"), d / "run", progress=False)
    return d / "run" / "policy.ckpt"


def test_sigterm_to_an_evaluation_parent_ends_every_worker(lines_policy, tmp_path):
    """SIGTERM to evaluate.py while two workers run endless episodes: it exits 143 (interrupted) with
    one line, no metrics.json, and no worker process left behind (not even one stuck in an episode)."""
    import subprocess
    import sys

    from conftest import ROOT, alive, children, wait_for, workers

    out = tmp_path / "eval"
    proc = subprocess.Popen([sys.executable, str(ROOT / "scripts" / "evaluate.py"), "--ckpt", str(lines_policy),
                             "--episodes", "4", "--horizon", "10000000", "--workers", "2", "--set", "num_envs=1",
                             "--out", str(out), "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_for(lambda: len(workers(proc.pid)) == 2, 300, "two evaluation workers", proc)
        pids = children(proc.pid)  # the workers, and multiprocessing's resource tracker
        time.sleep(3)  # into their first episodes (10^7 steps: they would run for half an hour)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 143, err
    assert "interrupted by SIGTERM" in err and "Traceback" not in err
    assert not (out / "metrics.json").exists()
    wait_for(lambda: not any(alive(p) for p in pids), 10, "the workers to be gone")


def test_experiment_with_evaluation_errors_is_not_recorded_as_finished(tmp_path, capsys):
    """Every final-evaluation episode fails (the environment breaks at its first step): the run is not
    finished (no final/metrics.json, exit 3, the records in final_errors/), and a rerun evaluates it
    again instead of skipping it."""
    import h5py
    import yaml

    from iris_vision.scripts import run_experiment

    from iris_helpers import write_lines

    data = write_lines(tmp_path / "lines.hdf5")
    with h5py.File(data, "a") as f:  # GraphReachEnv builds with it, and raises TypeError at its first step
        f["data"].attrs["env_args"] = json.dumps({**make_env_args(), "env_kwargs": {"max_step": "fast"}})
    cfg = {"name": "broken", "dataset": str(data), "algos": ["bc"], "seeds": [0], "subsets": ["train"],
           "train_overrides": ["train.max_steps=2", "train.batch_size=16", "train.precision=32-true", "algo.actor.hidden=[16]"],
           "final_eval": {"episodes": 2, "horizon": 30, "workers": 0}}
    (tmp_path / "exp.yaml").write_text(yaml.safe_dump(cfg))
    argv = ["--config", str(tmp_path / "exp.yaml"), "--out", str(tmp_path / "run"), "--quiet"]
    run = tmp_path / "run" / "train" / "bc" / "seed_0"
    assert run_experiment.main(argv) == 3
    assert "2 of 2 final-evaluation episodes ended in an error" in capsys.readouterr().err
    assert (run / "policy.ckpt").exists() and not (run / "final" / "metrics.json").exists()
    record = json.loads((run / "final_errors" / "metrics.json").read_text())
    assert record["errors"] == 2 and "TypeError" in record["per_episode"][0]["error"]
    before = (run / "final_errors" / "metrics.json").stat().st_mtime_ns
    assert run_experiment.main(argv) == 3  # evaluated again, not skipped as finished
    assert (run / "final_errors" / "metrics.json").stat().st_mtime_ns != before
    assert not (run / "final" / "metrics.json").exists()
