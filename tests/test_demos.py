"""Scripted demonstrations: Lift and Graph Reach, collection, masks, statistics."""

import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from iris_vision.data.robomimic_hdf5 import demo_names, open_dataset, read_demo, read_masks
from iris_vision.demos.collect import CollectSpec, collect
from iris_vision.envs.graph_reach import GOAL, GOAL_RADIUS, START, GraphReachEnv, grid_points

from conftest import ROOT

COLLECT = str(ROOT / "scripts" / "collect_demos.py")


def actions_of(path):
    with h5py.File(path, "r") as f:
        return [f["data"][n]["actions"][()] for n in demo_names(f)]


@pytest.fixture(scope="module")
def lift_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("lift") / "lift.hdf5"
    report = collect(CollectSpec(task="lift", seed=0), 2, path, workers=1, progress=False)
    assert report.kept == 2 and report.attempted >= 2
    return path


@pytest.fixture(scope="module")
def graph_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("graph") / "graph.hdf5"
    collect(CollectSpec(task="graph_reach", seed=0), 20, path, workers=1, progress=False)
    return path


def test_graph_reach_geometry_and_success():
    pts = grid_points()
    assert pts.shape == (25, 2) and pts.min() == 0 and pts.max() == 4
    assert any(np.array_equal(p, START) for p in pts) and any(np.array_equal(p, GOAL) for p in pts)
    env = GraphReachEnv()
    assert np.array_equal(env.reset(seed=1)["agent_pos"], START)
    assert not env.is_success()
    env.set_state(GOAL + [GOAL_RADIUS * 1.5, 0])
    assert not env.is_success()
    env.set_state(GOAL + [GOAL_RADIUS * 0.5, 0])
    assert env.is_success()
    env.set_state(np.array([0.0, 0.0]))
    env.step(np.array([-5.0, -5.0]))  # clipped action, clipped to the plane
    assert np.array_equal(env.get_state(), [0.0, 0.0])
    image = GraphReachEnv(image_size=64).render()
    assert image.shape == (64, 64, 3) and image.dtype == np.uint8
    assert ((image[..., 0] > 180) & (image[..., 1] < 80)).any(), "the red agent is drawn"


def ends_in_success_graph(demo):
    """Success at the demo's final state, not before its last action."""
    env = GraphReachEnv()
    env.set_state(demo.states[-1])
    before = env.is_success()
    env.set_state(demo.attrs["final_state"])
    return env.is_success() and not before


def test_graph_reach_demos(graph_file):
    with open_dataset(graph_file, require_states=False) as f:
        names = demo_names(f)
        demos = [read_demo(f, n) for n in names]
        masks = read_masks(f)
    lengths = np.array([len(d) for d in demos])
    assert lengths.std() > 0.15 * lengths.mean(), "lengths should spread widely"
    for d in demos:
        assert d.rewards.sum() == 1 and d.rewards[-1] == 1 and d.dones[-1] == 1
        assert ends_in_success_graph(d)
        # robomimic's layout: next_obs[t] = obs[t+1]; the last is the final (goal) state
        assert np.array_equal(d.next_obs["agent_pos"][:-1], d.obs["agent_pos"][1:])
        assert np.array_equal(d.next_obs["agent_pos"][-1], d.attrs["final_state"])
        assert {"strategy", "detour_rows", "noise_scale"} <= set(d.attrs)
    # Detours cost time: demos that leave the central row are slower on average.
    central = [len(d) for d in demos if d.attrs["detour_rows"] == 0]
    detour = [len(d) for d in demos if d.attrs["detour_rows"] > 0]
    if central and detour:
        assert np.mean(central) < np.mean(detour)
    check_masks(masks, names, lengths)


def check_masks(masks, names, lengths):
    assert set(masks["train"]).isdisjoint(masks["valid"])
    assert sorted(masks["train"] + masks["valid"], key=names.index) == names
    assert set(masks["best_10"]) <= set(masks["best_50"])
    by_name = dict(zip(names, lengths))
    slowest_best = max(by_name[n] for n in masks["best_50"])
    fastest_rest = min((by_name[n] for n in names if n not in masks["best_50"]), default=np.inf)
    assert slowest_best <= fastest_rest
    assert len(masks["best_50"]) == round(len(names) * 0.5) and len(masks["best_10"]) == max(1, round(len(names) * 0.1))


def test_seeds_reproduce_and_workers_do_not_matter(graph_file, tmp_path):
    same = tmp_path / "same.hdf5"
    collect(CollectSpec(task="graph_reach", seed=0), 20, same, workers=2, progress=False)
    assert all(np.array_equal(a, b) for a, b in zip(actions_of(graph_file), actions_of(same)))
    other = tmp_path / "other.hdf5"
    collect(CollectSpec(task="graph_reach", seed=1), 3, other, workers=1, progress=False)
    assert not np.array_equal(actions_of(graph_file)[0], actions_of(other)[0])


def assert_robosuite_demos_end_in_success(path, object_key):
    from iris_vision.envs.robosuite_env import RobosuiteEnv
    from iris_vision.envs.robosuite_tasks import env_args_from_json

    with open_dataset(path, require_states=True) as f:
        # Another process's env, rebuilt from the file alone (a different model seed, then the file's model).
        fresh = RobosuiteEnv(env_args_from_json(f["data"].attrs["env_args"]), model_seed=123)
        for name in demo_names(f):
            demo = read_demo(f, name)
            assert demo.rewards.sum() == 1 and demo.rewards[-1] == 1
            assert {"strategy", "detours", "pause_steps", "regrasps", "noise_scale", "speed"} <= set(demo.attrs)
            assert {"robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos", object_key, "object-state"} <= set(demo.obs)
            fresh.reset_to(demo.model_file, demo.states[-1])
            assert not fresh.is_success(), f"{name} succeeded before its last action"
            fresh.reset_to(demo.model_file, demo.attrs["final_state"])
            assert fresh.is_success(), f"{name} does not end in success when its final state is replayed"
            # robomimic's layout: next_obs[t] = obs[t+1], the last one observed in the final state, and
            # "object" (robomimic's name for object-state) beside robosuite's keys
            assert set(demo.next_obs) == set(demo.obs) and np.array_equal(demo.obs["object"], demo.obs["object-state"])
            assert all(np.array_equal(demo.next_obs[k][:-1], demo.obs[k][1:]) for k in demo.obs)
            final = fresh.env._get_observations(force_update=True)[object_key]
            assert np.allclose(demo.next_obs[object_key][-1], final, atol=1e-3)
        fresh.close()


def test_lift_demos_end_in_success_in_a_fresh_env(lift_file):
    assert_robosuite_demos_end_in_success(lift_file, "cube_pos")


def test_can_demo_ends_in_success_in_a_fresh_env(tmp_path):
    path = tmp_path / "can.hdf5"
    report = collect(CollectSpec(task="can", seed=0), 1, path, workers=1, progress=False)
    assert report.kept == 1
    assert_robosuite_demos_end_in_success(path, "Can_pos")


def test_collection_resumes_after_kill(lift_file, tmp_path):
    out = tmp_path / "resumed.hdf5"
    parts = tmp_path / "resumed.hdf5.parts"
    cmd = [sys.executable, COLLECT, "--task", "lift", "--num-demos", "2", "--seed", "0", "--workers", "1",
           "--quiet", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 180
    while not list(parts.glob("attempt_*.h5")) and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not out.exists() and len(list(parts.glob("attempt_*.h5"))) == 1
    subprocess.run(cmd, check=True, capture_output=True)
    assert not parts.exists()
    assert all(np.array_equal(a, b) for a, b in zip(actions_of(lift_file), actions_of(out)))


def test_dataset_info_on_a_file_we_did_not_write(tmp_path, capsys):
    from iris_vision.scripts import dataset_info

    path = tmp_path / "foreign.hdf5"
    with h5py.File(path, "w") as f:
        data = f.create_group("data")
        data.attrs["env_args"] = '{"env_name": "Lift", "type": 1, "env_kwargs": {}}'
        for i, n in enumerate((30, 45, 60)):
            g = data.create_group(f"demo_{i}")
            g.create_dataset("actions", data=np.zeros((n, 7)))
            g.create_dataset("obs/robot0_eef_pos", data=np.zeros((n, 3)))
    assert dataset_info.main(["--dataset", str(path), "--out-dir", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert "demos: 3" in text and "transitions: 135" in text and "mean 45.0" in text
    assert (tmp_path / "foreign_lengths.png").stat().st_size > 1000


def test_graph_reach_frames_render_through_render_images(graph_file, tmp_path):
    """The image pipeline runs on Graph Reach too, cheaply: no model_file, no GL."""
    from iris_vision.scripts import render_images

    small = tmp_path / "two.hdf5"
    collect(CollectSpec(task="graph_reach", seed=0), 2, small, workers=1, progress=False)
    out = tmp_path / "frames.hdf5"
    assert render_images.main(["--dataset", str(small), "--out", str(out), "--size", "32", "--workers", "1", "--quiet"]) == 0
    with h5py.File(out, "r") as f, h5py.File(small, "r") as src:
        frames = f["data/demo_0/obs/frontview_image"][()]
        assert frames.shape == (len(src["data/demo_0/actions"]), 32, 32, 3)
        assert not np.array_equal(frames[0], frames[-1]), "the agent moves across the frames"


def test_collection_survives_a_killed_worker(graph_file, tmp_path):
    """SIGKILL to a collect worker mid-run: its attempt is run again by a new worker (same seed), so the
    file is the one a single worker writes, and the run ends instead of waiting on the lost attempt.
    80 demos, so that plenty are left when the kill lands (20 took ~1.7 s: the kill could find the
    worker idle at the end, with no attempt to lose); attempt k has seed + k, so its first 20 are
    graph_file's."""
    from conftest import wait_for, workers

    out, parts = tmp_path / "killed.hdf5", tmp_path / "killed.hdf5.parts"
    proc = subprocess.Popen([sys.executable, COLLECT, "--task", "graph_reach", "--num-demos", "80", "--seed", "0",
                             "--workers", "2", "--quiet", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_for(lambda: list(parts.glob("attempt_*.h5")), 300, "a first attempt", proc)
        os.kill(workers(proc.pid)[0], signal.SIGKILL)
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    assert "its worker died (exit code -9)" in err
    killed = actions_of(out)
    assert len(killed) == 80
    assert all(np.array_equal(a, b) for a, b in zip(actions_of(graph_file), killed[:20], strict=True))
