"""Windows, goals and transitions index the right steps of robomimic-layout files."""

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
    with pytest.raises(DatasetError, match=r"mask/best_10.*\n  fix: pick one"):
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

    frames = lambda n: np.repeat(np.arange(n, dtype=np.uint8)[:, None, None, None], 8 * 8 * 3, 1).reshape(n, 8, 8, 3)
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
