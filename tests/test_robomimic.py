"""robomimic 0.3.0 and this project on each other's files, each with its own defaults.

- robomimic's SequenceDataset, built the way its IRIS and BCQ training build it (load_next_obs=True,
  its seq_length, its default observation keys), reads what collect_demos.py, render_images.py and
  encode_landmarks.py write.
- A file that robomimic's dataset_states_to_obs.py makes from ours trains here with the default
  keys, and the policy evaluates. A partial conversion (--n K) keeps the full file's masks: a
  warning, and only a run on such a mask is refused.

Skipped only when robomimic is not installed: pip install -e ".[robomimic]".
"""

import json
import logging
import os
import subprocess
import sys

import h5py
import numpy as np
import pytest

pytest.importorskip("robomimic", reason='robomimic is an optional extra: pip install -e ".[robomimic]"')

# BC with a tiny actor: two gradient steps show that the data loads and trains.
TINY_BC = ["--algo", "bc", "--max-steps", "2", "--quiet", "--set", "algo.actor.hidden=[16]", "--set", "train.batch_size=16",
           "--set", "train.precision=32-true", "--set", "train.log_every=1"]
LANDMARK_TINY = [flag for item in ["data.batch_size=4", "data.valid_frames=8", "model.width=16", "trainer.val_every_steps=2",
                                   "trainer.checkpoint_every_steps=2", "trainer.accelerator=cpu"] for flag in ("--set", item)]


def robomimic_training_set(path, algo: str, extra_low_dim=(), rgb=()):
    """The training set robomimic's train.py would build from `path` for `algo`, with its default
    config (observation keys included); `extra_low_dim` / `rgb` add keys to the actor's observations."""
    import robomimic.utils.file_utils as FileUtils
    import robomimic.utils.obs_utils as ObsUtils
    import robomimic.utils.train_utils as TrainUtils
    from robomimic.config import config_factory

    config = config_factory(algo)
    with config.values_unlocked():
        config.train.data = str(path)
        obs = config.observation.actor.modalities.obs if algo == "iris" else config.observation.modalities.obs
        obs.low_dim = list(obs.low_dim) + list(extra_low_dim)
        obs.rgb = list(rgb)
    assert config.train.hdf5_load_next_obs  # what its BCQ and IRIS train with
    ObsUtils.initialize_obs_utils_with_config(config)
    shape_meta = FileUtils.get_shape_metadata_from_dataset(config.train.data, all_obs_keys=config.all_obs_keys)
    trainset, _ = TrainUtils.load_data_for_training(config, obs_keys=shape_meta["all_obs_keys"])
    return trainset, config


def run_robomimic_script(stub_dir, module: str, *args: str) -> None:
    """Run one of robomimic's scripts in its own process, with the mujoco_py stub on the path."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(stub_dir), os.environ.get("PYTHONPATH")]))}
    result = subprocess.run([sys.executable, "-m", module, *args], env=env, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("robomimic")


@pytest.fixture(scope="module")
def mujoco_py_stub(work):
    """robomimic's robosuite wrapper imports mujoco_py (MuJoCo 2.1's bindings) at module level, and
    on the paths used here never calls it; mujoco_py cannot be installed beside mujoco 3."""
    stub = work / "stub"
    (stub / "mujoco_py").mkdir(parents=True)
    (stub / "mujoco_py" / "__init__.py").write_text('"""Stand-in for mujoco_py: robomimic.envs.env_robosuite imports it."""\n')
    return stub


@pytest.fixture(scope="module")
def collected(work):
    """Two scripted Lift demos from scripts/collect_demos.py."""
    from iris_vision.scripts import collect_demos

    path = work / "lift.hdf5"
    argv = ["--task", "lift", "--num-demos", "2", "--seed", "0", "--workers", "1", "--quiet", "--out", str(path)]
    assert collect_demos.main(argv) == 0
    return path


@pytest.fixture(scope="module")
def encoded(rendered_lift_file, work):
    """rendered_lift_file (scripts/render_images.py) with landmarks from scripts/encode_landmarks.py."""
    from iris_vision.scripts import encode_landmarks, pretrain_landmarks

    assert pretrain_landmarks.main(["--dataset", str(rendered_lift_file), "--out", str(work / "lm"), "--max-steps", "2",
                                    "--quiet", *LANDMARK_TINY]) == 0
    path = work / "encoded.hdf5"
    assert encode_landmarks.main(["--ckpt", str(work / "lm" / "landmarks.ckpt"), "--dataset", str(rendered_lift_file),
                                  "--out", str(path), "--quiet"]) == 0
    return path


def check_next_obs_follows_obs(trainset, keys):
    """In robomimic's windows, next_obs[t] is obs[t+1] (items 0 and 1: the first demo's first windows)."""
    item, following = trainset[0], trainset[1]  # windows at steps 0 and 1
    assert set(item["next_obs"]) == set(keys)
    for key in keys:
        assert np.array_equal(item["next_obs"][key][:-1], item["obs"][key][1:]), key
        assert np.array_equal(item["next_obs"][key][0], following["obs"][key][0]), key  # also for windows of one step


@pytest.mark.parametrize("algo", ["iris", "bcq"])
def test_robomimic_reads_collected_demos_as_its_training_does(collected, algo):
    trainset, config = robomimic_training_set(collected, algo)
    keys = ["object", "robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos"]  # robomimic's default low-dim keys
    assert sorted(config.all_obs_keys) == keys
    with h5py.File(collected, "r") as f:
        assert len(trainset) == sum(len(f["data"][n]["actions"]) for n in f["data"])  # a window at every step
    check_next_obs_follows_obs(trainset, keys)
    item = trainset[0]
    assert item["obs"]["object"].shape == (config.train.seq_length, 10) and item["actions"].shape[-1] == 7


def test_robomimic_reads_rendered_and_encoded_files(rendered_lift_file, encoded):
    defaults = ["object", "robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos"]
    trainset, _ = robomimic_training_set(rendered_lift_file, "iris", rgb=["frontview_image"])
    check_next_obs_follows_obs(trainset, [*defaults, "frontview_image"])
    assert trainset[0]["next_obs"]["frontview_image"].shape[1:] == (128, 128, 3)
    trainset, _ = robomimic_training_set(encoded, "iris", extra_low_dim=["landmarks"], rgb=["frontview_image"])
    check_next_obs_follows_obs(trainset, [*defaults, "frontview_image", "landmarks"])
    assert trainset[0]["next_obs"]["landmarks"].shape[1:] == (32,)


@pytest.fixture(scope="module")
def converted(collected, mujoco_py_stub):
    """robomimic's dataset_states_to_obs.py on our demos: all of them, and (--n 1) the first only."""
    for name, extra in (("converted.hdf5", []), ("first.hdf5", ["--n", "1"])):
        run_robomimic_script(mujoco_py_stub, "robomimic.scripts.dataset_states_to_obs", "--dataset", str(collected),
                             "--output_name", name, "--done_mode", "2", *extra)
    return collected.with_name("converted.hdf5"), collected.with_name("first.hdf5")


def test_a_robomimic_converted_file_trains_and_evaluates_with_the_default_keys(converted, tmp_path):
    from iris_vision.algos import load_policy
    from iris_vision.scripts import evaluate as evaluate_script
    from iris_vision.scripts import train_iris

    path, _ = converted
    with h5py.File(path, "r") as f:
        stored = set(f["data/demo_0/obs"])
    assert "object" in stored and "object-state" not in stored  # robomimic's name, not robosuite's
    run = tmp_path / "run"
    assert train_iris.main(["--dataset", str(path), "--out", str(run), *TINY_BC]) == 0  # default filter key, train
    policy = load_policy(run / "policy.ckpt")
    assert policy.spec.keys == ["robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos", "object"]
    assert policy.spec.dims == [3, 4, 2, 10]
    # Live observations come from robosuite, which says object-state: the evaluator maps robomimic's name.
    out = tmp_path / "eval"
    assert evaluate_script.main(["--ckpt", str(run / "policy.ckpt"), "--episodes", "1", "--horizon", "3", "--workers", "0",
                                 "--out", str(out), "--quiet"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["errors"] == 0 and metrics["episodes"] == 1


def test_a_partial_conversion_warns_of_its_masks_and_refuses_only_a_run_on_one(converted, tmp_path, caplog, capsys):
    from iris_vision.scripts import train_iris

    _, first = converted
    with h5py.File(first, "r") as f:
        assert list(f["data"]) == ["demo_0"] and b"demo_1" in list(f["mask/train"][()])  # robomimic copied the full file's masks
    with caplog.at_level(logging.WARNING):
        assert train_iris.main(["--dataset", str(first), "--out", str(tmp_path / "train"), *TINY_BC]) == 2
    err = capsys.readouterr().err
    assert "'mask/train': names demos the file lacks (demo_1)" in err and "fix:" in err and "Traceback" not in err
    assert "'mask/train' names demos the file lacks (demo_1)" in caplog.text
    assert train_iris.main(["--dataset", str(first), "--out", str(tmp_path / "all"), "--filter-key", "none", *TINY_BC]) == 0
