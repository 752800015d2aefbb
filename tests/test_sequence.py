"""Windows, goals and transitions index the right steps of robomimic-layout files."""

import numpy as np
import pytest
import torch

from iris_vision.algos.value import window_transition
from iris_vision.data.robomimic_hdf5 import DatasetError
from iris_vision.data.sequence import DataConfig, SequenceDataModule

from iris_helpers import write_lines


@pytest.fixture
def lines(tmp_path):
    return write_lines(tmp_path / "lines.hdf5", lengths=(30, 25, 3))


def test_windows_goals_and_demo_ends(lines):
    dm = SequenceDataModule(DataConfig(path=str(lines), seq_length=10, pad_end=False))
    assert dm.spec.keys == ["agent_pos"] and dm.spec.dims == [2]  # Graph Reach's default key
    # starts 0..N-T per demo, one padded window for the 3-step demo
    assert len(dm.sampler) == 21 + 16 + 1
    w = dm.sampler.window(torch.arange(len(dm.sampler)))
    obs, mask = w["obs"][..., 0], w["mask"]
    # demo 0, start 5: s_5..s_15, goal s_15
    assert obs[5].tolist() == [float(5 + k) for k in range(11)]
    # demo 0's last window ends on its last step; s_N (no next_obs) repeats s_{N-1}
    assert obs[20, -1].item() == 29.0 and w["dones"][20, -1].item() == 1 and w["rewards"][20].sum().item() == 1
    # demo 1 starts at row 100
    assert obs[21, 0].item() == 100.0 and obs[21 + 15, -1].item() == 124.0
    # the short demo: 3 valid steps, then padding that repeats the last observation with no reward
    short = len(dm.sampler) - 1
    assert mask[short].tolist() == [1, 1, 1] + [0] * 7
    assert obs[short].tolist() == [200.0, 201.0, 202.0] + [202.0] * 8
    assert w["rewards"][short].tolist() == [0, 0, 1] + [0] * 7


def test_transition_is_the_window_end_and_terminal_not_bootstrapped(lines):
    dm = SequenceDataModule(DataConfig(path=str(lines), seq_length=10, pad_end=False))
    w = dm.sampler.window(torch.tensor([5, 20, len(dm.sampler) - 1]))
    obs = w["obs"]
    tr = window_transition(obs, w, n=1, gamma=0.9)
    # Algorithm 1: (s_{t+T-1}, a_{t+T-1}, r, s_{t+T})
    assert tr["obs"][:, 0].tolist() == [14.0, 29.0, 202.0]
    assert tr["next_obs"][:, 0].tolist() == [15.0, 29.0, 202.0]  # s_N repeats s_{N-1} without next_obs
    assert tr["return"].tolist() == [0.0, 1.0, 1.0]
    assert tr["discount"].tolist() == pytest.approx([0.9, 0.0, 0.0])
    tr3 = window_transition(obs, w, n=3, gamma=0.9)
    assert tr3["obs"][:, 0].tolist() == [12.0, 27.0, 200.0]
    assert tr3["return"].tolist() == pytest.approx([0.0, 0.81, 0.81])
    assert tr3["discount"].tolist() == pytest.approx([0.729, 0.0, 0.0])


def test_padded_windows_start_at_every_step_and_back_up_the_final_reward(lines):
    dm = SequenceDataModule(DataConfig(path=str(lines), seq_length=10))  # pad_end is the default
    assert len(dm.sampler) == 30 + 25 + 3
    w = dm.sampler.window(torch.arange(30))  # demo 0's windows, from step 0 to step 29
    assert w["mask"][27].tolist() == [1, 1, 1] + [0] * 7 and w["obs"][27, :, 0].tolist() == [27, 28, 29] + [29] * 8
    assert w["rewards"][29].tolist() == [1] + [0] * 9
    # Every one of the last n-1 states starts a transition that ends in the terminal (no bootstrap), so
    # an n-step backup trains on them rather than only bootstrapping from them.
    tr = window_transition(w["obs"], w, n=5, gamma=0.9)
    assert tr["obs"][25:, 0].tolist() == [25, 26, 27, 28, 29]
    assert tr["return"][25:].tolist() == pytest.approx([0.9**4, 0.9**3, 0.9**2, 0.9, 1.0])
    assert tr["discount"][25:].tolist() == [0.0] * 5
    assert tr["obs"][19, 0].item() == 24 and tr["discount"][19].item() == pytest.approx(0.9**5)  # s_24 -> s_29 bootstraps


def test_next_obs_supplies_the_final_state(tmp_path):
    import h5py
    import numpy as np

    path = write_lines(tmp_path / "l.hdf5", lengths=(5,))
    with h5py.File(path, "a") as f:
        f["data/demo_0/next_obs/agent_pos"] = f["data/demo_0/obs/agent_pos"][()] + 1
    dm = SequenceDataModule(DataConfig(path=str(path), seq_length=5))
    assert dm.sampler.window(torch.tensor([0]))["obs"][0, :, 0].tolist() == [0, 1, 2, 3, 4, 5]
    assert np.isclose(dm.obs_stats()[0][0].item(), 2.5)


def test_filter_keys_and_clear_errors(lines):
    dm = SequenceDataModule(DataConfig(path=str(lines), seq_length=4, filter_key="valid"))
    assert dm.seq.names == ["demo_0"]
    with pytest.raises(DatasetError, match=r"mask/best_10.*; fix: pick one"):
        SequenceDataModule(DataConfig(path=str(lines), filter_key="best_10"))
    with pytest.raises(DatasetError, match=r"demo_0: 'obs/cube_pos'.*has no observation"):
        SequenceDataModule(DataConfig(path=str(lines), obs_keys=["cube_pos"]))
    with pytest.raises(DatasetError, match=r"obs/landmarks.*--landmark-ckpt"):
        SequenceDataModule(DataConfig(path=str(lines), obs_mode="image"))


class _MeanColourEncoder:
    """Stands in for landmark.encoder.LandmarkEncoder: uint8 (B, H, W, 3) -> (B, 32)."""

    camera, image_size = "frontview", 8

    def __call__(self, frames):
        frames = torch.as_tensor(frames).float()
        return frames.mean(dim=(1, 2, 3)).unsqueeze(1).repeat(1, 32)


def test_landmarks_computed_from_frames(tmp_path):
    import numpy as np

    def frames(n):
        return np.repeat(np.arange(n, dtype=np.uint8)[:, None, None, None], 8 * 8 * 3, 1).reshape(n, 8, 8, 3)

    path = write_lines(tmp_path / "frames.hdf5", lengths=(12, 5), extra_obs={"frontview_image": frames})
    ckpt = tmp_path / "enc.ckpt"
    ckpt.write_bytes(b"weights")
    dm = SequenceDataModule(DataConfig(path=str(path), obs_mode="image", seq_length=4, landmark_ckpt=str(ckpt)),
                            encoder=_MeanColourEncoder())
    assert dm.spec.keys == ["landmarks"] and dm.spec.dims == [32] and dm.spec.camera == "frontview"
    assert dm.spec.image_size == 8 and dm.spec.landmark_sha256 is not None
    w = dm.sampler.window(torch.tensor([0, 12]))  # demo 0 from step 0; demo 1 from step 0 (demo 0 starts 12 windows)
    assert w["obs"][0, :, 0].tolist() == [0, 1, 2, 3, 4]
    assert w["obs"][1, :, 5].tolist() == [0, 1, 2, 3, 4]


# --- observation modes and their normalisation ----------------------------------------------------
def _robot_file(path, lengths=(40, 30), proprio: bool = True):
    """Lines with 32-D landmarks (16 moving over [-1, 1], dim 0 nearly static: sub-pixel jitter) and,
    with `proprio`, the robot's eef pose and gripper as robosuite stores them."""
    import numpy as np

    rng = np.random.default_rng(0)

    def landmarks(n):
        codes = rng.uniform(-1, 1, (n, 32)).astype(np.float32)
        codes[:, 0] = 0.3 + rng.normal(0, 5e-3, n)  # a landmark that barely moves: jitter of ~0.3 px of a 128 px frame
        return codes

    extra = {"landmarks": landmarks}
    if proprio:
        extra.update({"robot0_eef_pos": lambda n: rng.normal(0, 0.05, (n, 3)),
                      "robot0_eef_quat": lambda n: rng.normal(0, 1e-4, (n, 4)) + [1, 0, 0, 0],
                      "robot0_gripper_qpos": lambda n: rng.uniform(-0.04, 0.04, (n, 2))})
    return write_lines(path, lengths=lengths, extra_obs=extra)


def test_observation_mode_sets_the_keys_and_input_width(tmp_path):
    from iris_vision.envs.robosuite_tasks import PROPRIO_KEYS

    path = _robot_file(tmp_path / "robot.hdf5")
    image = SequenceDataModule(DataConfig(path=str(path), obs_mode="image", seq_length=4))
    both = SequenceDataModule(DataConfig(path=str(path), obs_mode="image_proprio", seq_length=4))
    assert image.spec.keys == ["landmarks"] and image.spec.dim == 32 and image.seq.obs.shape[1] == 32
    assert both.spec.mode == "image_proprio" and both.spec.keys == ["landmarks", *PROPRIO_KEYS]
    assert both.spec.dims == [32, 3, 4, 2] and both.spec.dim == 41 and both.seq.obs.shape[1] == 41
    assert both.spec.image and image.spec.image and both.spec.columns("robot0_eef_quat") == slice(35, 39)
    # each row is the keys concatenated in the spec's order
    import h5py

    with h5py.File(path, "r") as f:
        g = f["data/demo_0/obs"]
        row = np.concatenate([g[k][3] for k in both.spec.keys]).astype(np.float32)
    assert torch.equal(both.seq.obs[3], torch.from_numpy(row))
    with pytest.raises(ValueError, match="image_proprio"):
        SequenceDataModule(DataConfig(path=str(path), obs_mode="pixels"))


def test_image_proprio_without_proprio_keys_is_a_clear_error(tmp_path):
    path = _robot_file(tmp_path / "frames_only.hdf5", proprio=False)
    with pytest.raises(DatasetError, match=r"'obs/robot0_eef_pos'.*has no observation.*; fix: --obs image_proprio needs"):
        SequenceDataModule(DataConfig(path=str(path), obs_mode="image_proprio"))
    SequenceDataModule(DataConfig(path=str(path), obs_mode="image"))  # landmarks alone are enough for image
    with pytest.raises(DatasetError, match=r"is a Graph Reach file: --obs image_relative needs a robot's end effector; "
                                           r"fix: train with --obs image"):
        SequenceDataModule(DataConfig(path=str(path), obs_mode="image_relative"))


def test_resuming_in_another_observation_mode_is_a_clear_error(tmp_path):
    path = _robot_file(tmp_path / "robot.hdf5")
    image = SequenceDataModule(DataConfig(path=str(path), obs_mode="image", seq_length=4)).spec
    both = SequenceDataModule(DataConfig(path=str(path), obs_mode="image_proprio", seq_length=4)).spec
    with pytest.raises(DatasetError, match=r"checkpoint was trained with --obs image, this run asks for --obs image_proprio"):
        image.check_matches(both, path)
    both.check_matches(both, path)


def test_a_static_landmark_is_not_blown_up_to_unit_variance(tmp_path):
    path = _robot_file(tmp_path / "robot.hdf5")
    dm = SequenceDataModule(DataConfig(path=str(path), obs_mode="image_proprio", seq_length=4, filter_key=None))
    mean, std = dm.obs_stats()
    z = (dm.seq.obs - mean) / std
    lm = dm.spec.columns("landmarks")
    # one scale for every landmark coordinate: the pooled std (uniform on [-1, 1]: ~0.57 over 31 moving dims)
    assert torch.all(std[lm] == std[0]) and 0.5 < std[0].item() < 0.6
    assert z[:, 0].std().item() < 0.02  # the jitter stays jitter (per-dim z-scores made it unit variance)
    assert 0.9 < z[:, 1].std().item() < 1.2  # a moving landmark is still of order one
    # low-dim keys keep their own per-dimension statistics
    for key in ("robot0_eef_pos", "robot0_gripper_qpos"):
        cols = dm.spec.columns(key)
        assert torch.allclose(std[cols], dm.seq.obs[:, cols].std(0).clamp(min=1e-3))
        assert torch.allclose(z[:, cols].std(0), torch.ones(cols.stop - cols.start), atol=1e-4)
    # IRIS's residual goal scale (T-step displacement std) shares the landmarks' pooling
    disp = dm.displacement_std(4)
    assert torch.all(disp[lm] == disp[0]) and (disp[0] / std[0]).item() > 0.5
    # low_dim runs are unchanged: per-dimension z-scores
    low = SequenceDataModule(DataConfig(path=str(path), seq_length=4, filter_key=None))
    assert torch.allclose(low.obs_stats()[1], low.seq.obs.std(0).clamp(min=1e-3))


def test_default_keys_take_robomimic_s_name_for_the_object_state(tmp_path):
    """Files made by robomimic's dataset_states_to_obs.py store robosuite's object-state as "object";
    ours store both names, and train on robosuite's."""
    from iris_vision.data.robomimic_hdf5 import Demo, write_dataset

    rng = np.random.default_rng(0)

    def demo(n, object_keys):
        obs = {"robot0_eef_pos": rng.normal(size=(n, 3)), "robot0_eef_quat": rng.normal(size=(n, 4)),
               "robot0_gripper_qpos": rng.normal(size=(n, 2)), **{k: rng.normal(size=(n, 10)) for k in object_keys}}
        return Demo(actions=rng.uniform(-1, 1, (n, 7)), rewards=np.zeros(n), dones=np.zeros(n, np.int64), obs=obs)

    lift = {"env_name": "Lift", "type": 1, "env_kwargs": {}}
    for object_keys, expected in ((["object"], "object"), (["object", "object-state"], "object-state")):
        path = tmp_path / f"{expected}.hdf5"
        write_dataset(path, [demo(12, object_keys), demo(9, object_keys)], lift)
        dm = SequenceDataModule(DataConfig(path=str(path), filter_key=None, seq_length=4))
        assert dm.spec.keys == ["robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos", expected]
        assert dm.spec.dims == [3, 4, 2, 10]


def test_a_mask_naming_absent_demos_refuses_only_a_run_that_uses_it(lines, caplog):
    """robomimic's dataset_states_to_obs.py --n K keeps the full file's masks: other splits still train."""
    import h5py

    with h5py.File(lines, "a") as f:
        del f["mask/train"]
        f["mask/train"] = np.array([b"demo_0", b"demo_1", b"demo_7"])
    with pytest.raises(DatasetError, match=r"'mask/train': names demos the file lacks \(demo_7\)\W+fix: pick a filter key"):
        SequenceDataModule(DataConfig(path=str(lines), filter_key="train"))
    assert "'mask/train' names demos the file lacks (demo_7)" in caplog.text  # warned on opening, before the refusal
    assert SequenceDataModule(DataConfig(path=str(lines), filter_key="valid", seq_length=4)).seq.names == ["demo_0"]
    every = SequenceDataModule(DataConfig(path=str(lines), filter_key=None, seq_length=4))
    assert every.seq.names == ["demo_0", "demo_1", "demo_2"]
