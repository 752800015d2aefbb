"""The landmark encoder: geometry (softmax, warps, equivariance), training, checkpoints, encoding."""

import math
import shutil

import cv2
import h5py
import numpy as np
import pytest
import torch

from iris_common.config import apply_overrides, load_yaml
from landmark import LandmarkEncoder
from landmark.losses import equivariance
from landmark.spatial import gaussian_maps, pixel_centres, spatial_softmax
from landmark.warps import random_tps, warp_images, warp_points

from conftest import ROOT, assert_same, contents, sha256

TINY = ["data.batch_size=4", "data.valid_frames=8", "model.width=16", "trainer.val_every_steps=4",
        "trainer.checkpoint_every_steps=4", "trainer.accelerator=cpu"]
TINY_FLAGS = [flag for item in TINY for flag in ("--set", item)]


def blob_image(points: torch.Tensor, size: int = 128, std: float = 0.03) -> torch.Tensor:
    """(B, 2) points -> (B, 1, size, size) images of one small bright blob each."""
    return gaussian_maps(points[:, None], size, std)


def soft_argmax(images: torch.Tensor) -> torch.Tensor:
    """Where a Gaussian blob is: the softmax of its log is the normalised blob, whose mean is its centre."""
    return spatial_softmax(images.clamp_min(1e-20).log())


def test_spatial_softmax_recovers_blob_positions():
    points = torch.tensor([[[-0.5, 0.25], [0.7, -0.8], [0.0, 0.0]]])
    assert torch.allclose(soft_argmax(gaussian_maps(points, 64, std=0.05)), points, atol=1e-4)
    # a single hot pixel lands on that pixel's centre
    hot = torch.full((1, 1, 32, 32), -50.0)
    hot[0, 0, 5, 20] = 50.0
    centres = pixel_centres(32)
    assert torch.allclose(spatial_softmax(hot)[0, 0], torch.stack([centres[20], centres[5]]), atol=1e-5)


def test_tps_warp_moves_a_point_images_landmark_where_the_warp_maps_it():
    gen = torch.Generator().manual_seed(0)
    points = torch.tensor([[0.1, -0.2], [-0.3, 0.4], [0.25, 0.2], [0.0, 0.0]])
    warp = random_tps(len(points), torch.device("cpu"), generator=gen)
    warped = warp_images(blob_image(points), warp)
    found = soft_argmax(warped)[:, 0]  # where the blob is in the warped image
    moved = (found - points).norm(dim=-1)
    assert moved.min() > 0.03, "the warp should move the blobs"
    # the spline maps the warped image's blob back onto the original point: within half a pixel
    assert torch.allclose(warp_points(found[:, None], warp)[:, 0], points, atol=1 / 128)


def test_equivariance_loss_is_zero_for_an_equivariant_map_and_not_for_a_fixed_one():
    gen = torch.Generator().manual_seed(1)
    points = torch.rand(6, 2, generator=gen) - 0.5
    images = blob_image(points)
    warp = random_tps(len(points), torch.device("cpu"), generator=gen)
    detector = lambda x: soft_argmax(x)  # noqa: E731  (exactly equivariant: follows the blob)
    exact = equivariance(detector(images), warp_points(detector(warp_images(images, warp)), warp))
    fixed = lambda x: torch.zeros(len(x), 1, 2)  # noqa: E731  (ignores the image)
    ignorant = equivariance(fixed(images), warp_points(fixed(warp_images(images, warp)), warp))
    assert exact < (1 / 128) ** 2 and ignorant > 100 * exact  # within half a pixel, against far off


def test_tps_defaults_follow_dundar():
    warp = random_tps(64, torch.device("cpu"), generator=torch.Generator().manual_seed(2))
    centre = warp_points(torch.zeros(64, 1, 2), warp)[:, 0]
    assert centre.abs().max() <= 10 / 64 + 2 / 64 + 1e-3  # translation ±10 px plus ±2 px jitter, at 128 px
    assert math.isclose(warp.centres.shape[1], 100)


def test_config_overrides_and_unknown_keys():
    cfg = load_yaml(ROOT / "configs/landmark/lift.yaml")
    out = apply_overrides(cfg, ["data.batch_size=8", "loss.ssim=0"])
    assert out["data"]["batch_size"] == 8 and out["loss"]["ssim"] == 0 and cfg["data"]["batch_size"] == 32
    with pytest.raises(ValueError, match="unknown key 'data.bach_size'"):
        apply_overrides(cfg, ["data.bach_size=8"])


@pytest.mark.parametrize("transport, paste", [(False, "target"), (True, "target"), (True, "parts")])
def test_training_steps_lower_the_loss_on_real_frames(rendered_lift_file, transport, paste):
    from landmark.datamodule import LandmarkDataModule
    from landmark.train import build

    torch.manual_seed(0)
    cfg = apply_overrides(load_yaml(ROOT / "configs/landmark/lift.yaml"),
                          [*TINY, f"model.transport={transport}", f"model.paste={paste}"])
    module, dm = build(cfg, rendered_lift_file, progress=False)
    assert isinstance(dm, LandmarkDataModule)
    dm.setup()
    module.background.copy_(dm.background())
    batch = next(iter(dm.train_dataloader()))
    opt = module.configure_optimizers()
    first = module.losses(*batch, augment=False)["loss"].item()
    for _ in range(30):
        opt.zero_grad()
        module.losses(*batch, augment=True)["loss"].backward()
        opt.step()
    module.eval()
    assert module.losses(*batch, augment=False)["loss"].item() < 0.7 * first


@pytest.fixture(scope="module")
def trained(rendered_lift_file, tmp_path_factory):
    from iris_vision.scripts import pretrain_landmarks

    out = tmp_path_factory.mktemp("landmarks")
    assert pretrain_landmarks.main(["--dataset", str(rendered_lift_file), "--out", str(out), "--max-steps", "8",
                                    "--quiet", *TINY_FLAGS]) == 0
    return out


def test_pretrain_writes_checkpoints_config_logs_and_pictures(trained):
    assert (trained / "landmarks.ckpt").exists() and (trained / "checkpoints" / "last.ckpt").exists()
    assert sorted(p.name for p in (trained / "checkpoints").glob("step_*.ckpt")) == ["step_000004.ckpt", "step_000008.ckpt"]
    assert load_yaml(trained / "config.yaml")["data"]["batch_size"] == 4
    assert "train/loss" in (trained / "logs" / "version_0" / "metrics.csv").read_text()
    assert sorted(p.name for p in (trained / "pictures").glob("*.png")) == ["step_000004.png", "step_000008.png"]
    import cv2
    picture = cv2.imread(str(trained / "landmarks.png"))
    assert picture.shape[0] > 4 * 256 and picture.std() > 10


def test_a_run_can_start_from_another_runs_weights(trained, rendered_lift_file):
    from landmark.checkpoints import CheckpointError, load_checkpoint
    from landmark.train import build, load_init_weights

    cfg = apply_overrides(load_yaml(ROOT / "configs/landmark/lift.yaml"), [*TINY, "model.transport=true", "model.paste=parts"])
    module, _ = build(cfg, rendered_lift_file, progress=False)
    load_init_weights(module, trained / "landmarks.ckpt")
    saved = load_checkpoint(trained / "landmarks.ckpt")["state_dict"]
    assert all(v.equal(saved[f"model.{k}"]) for k, v in module.model.state_dict().items())
    wider, _ = build(apply_overrides(cfg, ["model.width=24"]), rendered_lift_file, progress=False)
    with pytest.raises(CheckpointError, match="do not fit this model.*same model.num_landmarks and model.width"):
        load_init_weights(wider, trained / "landmarks.ckpt")


def test_pretraining_from_init_weights_starts_at_them_and_records_them(trained, rendered_lift_file, tmp_path):
    from iris_common.files import file_sha256
    from iris_vision.scripts import pretrain_landmarks
    from landmark.checkpoints import load_checkpoint

    init = trained / "landmarks.ckpt"
    argv = ["--dataset", str(rendered_lift_file), "--max-steps", "1", "--quiet", *TINY_FLAGS,
            "--set", "optim.lr=0"]  # no step moves a weight: the run's weights are where it started
    assert pretrain_landmarks.main([*argv, "--out", str(tmp_path), "--set", f"trainer.init_weights={init}"]) == 0
    start, end = (load_checkpoint(p)["state_dict"] for p in (init, tmp_path / "landmarks.ckpt"))
    batch_norm_stats = ("running_mean", "running_var", "num_batches_tracked")  # a training step moves these
    weights = [k for k in start if k.startswith("model.") and not k.endswith(batch_norm_stats)]
    assert weights and all(end[k].equal(start[k]) for k in weights)
    assert load_yaml(tmp_path / "config.yaml")["init_weights_sha256"] == file_sha256(init)
    missing = ["--out", str(tmp_path / "missing"), "--set", "trainer.init_weights=nowhere.ckpt"]
    assert pretrain_landmarks.main([*argv, *missing]) == 2 and not (tmp_path / "missing" / "config.yaml").exists()


def test_resume_continues_the_step_count(trained, rendered_lift_file):
    from iris_vision.scripts import pretrain_landmarks

    assert pretrain_landmarks.main(["--dataset", str(rendered_lift_file), "--out", str(trained), "--max-steps", "12",
                                    "--quiet", *TINY_FLAGS]) == 0
    assert torch.load(trained / "landmarks.ckpt", weights_only=True)["global_step"] == 12
    assert (trained / "checkpoints" / "step_000012.ckpt").exists()


def test_a_copied_run_directory_resumes_into_its_own_last_checkpoint(trained, rendered_lift_file, tmp_path):
    """Lightning does not know a copied directory's last.ckpt as its own; it must overwrite it, not write
    last-v1.ckpt beside it, or the next resume would go back to the copied step."""
    from iris_vision.scripts import pretrain_landmarks

    copy = tmp_path / "copy"
    shutil.copytree(trained, copy)
    step = torch.load(copy / "checkpoints" / "last.ckpt", weights_only=True)["global_step"]
    assert pretrain_landmarks.main(["--dataset", str(rendered_lift_file), "--out", str(copy), "--max-steps", str(step + 2),
                                    "--quiet", *TINY_FLAGS]) == 0
    assert torch.load(copy / "checkpoints" / "last.ckpt", weights_only=True)["global_step"] == step + 2
    assert not list(copy.glob("checkpoints/last-*"))


def test_checkpoint_round_trip_gives_identical_deterministic_codes(trained, rendered_lift_file):
    with h5py.File(rendered_lift_file, "r") as f:
        frames = f["data/demo_1/obs/frontview_image"][()]
    a, b = LandmarkEncoder.load(trained / "landmarks.ckpt"), LandmarkEncoder.load(trained / "landmarks.ckpt")
    codes = a(frames)
    assert codes.shape == (len(frames), 32) and codes.dtype == torch.float32 and codes.abs().max() <= 1
    assert torch.equal(codes, b(frames)) and torch.equal(codes, a(frames))
    assert torch.allclose(a(torch.from_numpy(frames).float() / 255), codes, atol=1e-6)  # float frames alike


def test_encode_adds_landmarks_and_leaves_the_rest_byte_for_byte(trained, rendered_lift_file, tmp_path):
    from iris_vision.scripts import encode_landmarks

    before = sha256(rendered_lift_file)
    out = tmp_path / "encoded.hdf5"
    ckpt = trained / "landmarks.ckpt"
    assert encode_landmarks.main(["--ckpt", str(ckpt), "--dataset", str(rendered_lift_file), "--out", str(out), "--quiet"]) == 0
    assert sha256(rendered_lift_file) == before
    got, ref = contents(out), contents(rendered_lift_file)
    encoder = LandmarkEncoder.load(ckpt)
    with h5py.File(rendered_lift_file, "r") as f:
        for name in ("demo_0", "demo_1"):
            codes = got.pop(f"data/{name}/obs/landmarks")
            got.pop(f"data/{name}/obs/landmarks/@attrs")
            assert codes.dtype == np.float32
            assert np.array_equal(codes, encoder(f[f"data/{name}/obs/frontview_image"][()]).numpy())
            # next_obs/landmarks: obs's codes shifted by one (next_obs frames are obs frames shifted), the last of its own frame
            next_codes = got.pop(f"data/{name}/next_obs/landmarks")
            got.pop(f"data/{name}/next_obs/landmarks/@attrs")
            assert np.array_equal(next_codes[:-1], codes[1:])
            last = encoder(f[f"data/{name}/next_obs/frontview_image"][-1:]).numpy()
            assert np.allclose(next_codes[-1:], last, atol=1e-6)
    attrs = got["data/@attrs"]
    assert attrs.pop("landmark_ckpt") == str(ckpt) and attrs.pop("landmark_ckpt_sha256") == sha256(ckpt)
    assert attrs.pop("landmark_camera") == "frontview"
    assert_same(got, ref)


def test_checkpoint_that_does_not_match_the_dataset_is_a_clear_error(trained, rendered_lift_file, tmp_path, capsys):
    from iris_vision.scripts import encode_landmarks

    ckpt = trained / "landmarks.ckpt"
    state = torch.load(ckpt, weights_only=True)
    state["hyper_parameters"]["camera"] = "agentview"
    torch.save(state, tmp_path / "agentview.ckpt")
    assert encode_landmarks.main(["--ckpt", str(tmp_path / "agentview.ckpt"), "--dataset", str(rendered_lift_file),
                                  "--out", str(tmp_path / "x.hdf5"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "demo_0" in err and "obs/agentview_image" in err and "render_images.py" in err
    state["hyper_parameters"]["camera"] = "frontview"
    state["hyper_parameters"]["model"]["image_size"] = 84
    torch.save(state, tmp_path / "small.ckpt")
    assert encode_landmarks.main(["--ckpt", str(tmp_path / "small.ckpt"), "--dataset", str(rendered_lift_file),
                                  "--out", str(tmp_path / "y.hdf5"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "(84, 84, 3)" in err and "--size 84" in err
    assert not (tmp_path / "x.hdf5").exists() and not (tmp_path / "y.hdf5").exists()
    with pytest.raises(ValueError, match="expects \\(84, 84, 3\\) frames"):
        LandmarkEncoder.load(tmp_path / "small.ckpt")(np.zeros((1, 128, 128, 3), np.uint8))


def test_lattice_warp_matches_the_per_pixel_spline():
    gen = torch.Generator().manual_seed(3)
    images = torch.rand(4, 3, 128, 128, generator=gen)
    images = torch.nn.functional.avg_pool2d(images, 9, 1, 4)  # smooth, like rendered frames at this scale
    warp = random_tps(4, torch.device("cpu"), generator=gen)
    exact, fast = warp_images(images, warp, lattice=None), warp_images(images, warp, lattice=32)
    assert (exact - fast).abs().mean() < 2e-3 and not torch.allclose(exact, images, atol=1e-2)


def test_probe_scores_landmarks_beside_both_baselines(trained, rendered_lift_file, tmp_path, capsys):
    from iris_vision.scripts import probe_landmarks

    out, picture = tmp_path / "probe.md", tmp_path / "following.png"
    assert probe_landmarks.main(["--ckpt", str(trained / "landmarks.ckpt"), "--dataset", str(rendered_lift_file),
                                 "--out", str(out), "--picture", str(picture), "--quiet"]) == 0
    table = out.read_text()
    assert table in capsys.readouterr().out + "\n"
    for word in ("landmarks R²", "untrained R²", "pca32 R²", "| eef |", "| object |", "| object_at_rest |", "| gripper |",
                 "jitter", "following", "start spot"):
        assert word in table
    image = cv2.imread(str(picture))
    rows = 2 if "(0 frames)" in table else 4  # resting frames, and carried ones where a held-out demo lifts
    assert image.shape[0] == rows * (256 + 2) + 2 and image.shape[1] > 256  # each a frame, then its heatmap, 2x


@pytest.fixture
def encoded_lift_file(trained, rendered_lift_file, tmp_path):
    """(the landmark checkpoint, the frames file encoded with it by encode_landmarks.py), anew for each test: they change it."""
    from iris_vision.scripts import encode_landmarks

    ckpt, encoded = trained / "landmarks.ckpt", tmp_path / "encoded.hdf5"
    assert encode_landmarks.main(["--ckpt", str(ckpt), "--dataset", str(rendered_lift_file), "--out", str(encoded),
                                  "--quiet"]) == 0
    return ckpt, encoded


def test_probe_reads_the_codes_encode_stored_with_the_same_checkpoint(encoded_lift_file, rendered_lift_file):
    """A file that encode_landmarks.py wrote with this checkpoint is probed on its stored codes, as the frames
    it holds score; another checkpoint's codes are recomputed."""
    from iris_vision.eval.landmark_probe import probe

    ckpt, encoded = encoded_lift_file
    encoder = LandmarkEncoder.load(ckpt)
    fresh, stored = probe(encoder, rendered_lift_file, progress=False), probe(encoder, encoded, progress=False)
    assert stored.stored_codes and not fresh.stored_codes
    for target, score in fresh.scores["landmarks"].items():
        assert stored.scores["landmarks"][target] == pytest.approx(score, abs=1e-4)
    # the stored codes are what is scored: reversed in time, they score otherwise
    with h5py.File(encoded, "r+") as f:
        for name in f["data"]:
            codes = f[f"data/{name}/obs/landmarks"]
            codes[...] = codes[()][::-1]
    reversed_ = probe(encoder, encoded, progress=False)
    assert reversed_.stored_codes and reversed_.scores["landmarks"]["eef"] != pytest.approx(fresh.scores["landmarks"]["eef"])
    encoder.sha256 = "another checkpoint"
    assert not probe(encoder, encoded, progress=False).stored_codes


def test_training_reads_the_codes_encode_stored_with_its_landmark_checkpoint(encoded_lift_file, rendered_lift_file):
    """With --landmark-ckpt on a file encode_landmarks.py wrote with that checkpoint, training reads the stored
    codes, which are what encoding its frames gives."""
    from iris_vision.data.sequence import DataConfig, SequenceDataModule

    ckpt, encoded = encoded_lift_file
    encoder = LandmarkEncoder.load(ckpt)

    def data(path):
        return SequenceDataModule(DataConfig(path=str(path), obs_mode="image", filter_key=None, landmark_ckpt=str(ckpt)),
                                  encoder).seq

    from_frames = data(rendered_lift_file)
    assert torch.allclose(data(encoded).obs, from_frames.obs, atol=1e-5)
    # the stored codes are what is read: reversed in time, training sees them reversed
    with h5py.File(encoded, "r+") as f:
        for name in from_frames.names:
            for group in ("obs", "next_obs"):
                codes = f[f"data/{name}/{group}/landmarks"]
                codes[...] = codes[()][::-1]
        # each demo's N + 1 observations: obs, then next_obs's last
        codes = np.concatenate([np.concatenate([f[f"data/{n}/obs/landmarks"][()], f[f"data/{n}/next_obs/landmarks"][-1:]])
                                for n in from_frames.names])
    assert torch.equal(data(encoded).obs, torch.from_numpy(codes))


def test_shading_changes_brightness_smoothly_and_differently_across_the_frame():
    from landmark.warps import random_shading

    torch.manual_seed(0)
    grey = torch.full((8, 3, 128, 128), 0.5)
    out = random_shading(grey, 0.3)
    assert out.min() >= 0 and out.max() <= 1 and out.shape == grey.shape
    assert torch.equal(out[:, 0], out[:, 1])  # brightness only: the same gain on every channel
    gain = out[:, 0] / 0.5
    left, right = gain[:, :, :32].mean((1, 2)), gain[:, :, -32:].mean((1, 2))
    assert (left - right).abs().mean() > 0.05  # one side of a frame is brightened more than the other
    assert (gain[:, :, 1:] - gain[:, :, :-1]).abs().max() < 0.05  # smooth: no step between neighbouring pixels


def test_encoder_heatmaps_are_the_distributions_whose_means_are_its_codes(trained):
    enc = LandmarkEncoder.load(trained / "landmarks.ckpt")
    frames = torch.randint(0, 256, (3, 128, 128, 3), dtype=torch.uint8)
    maps = enc.heatmaps(frames)
    assert maps.shape == (3, 16, 32, 32) and torch.allclose(maps.sum((2, 3)), torch.ones(3, 16), atol=1e-5)
    c = pixel_centres(32)
    means = torch.stack([(maps.sum(2) * c).sum(-1), (maps.sum(3) * c).sum(-1)], -1)
    assert torch.allclose(means.reshape(3, -1), enc(frames), atol=1e-5)


def test_object_at_rest_is_each_demos_prefix_before_the_object_moves(rendered_lift_file):
    from iris_vision.eval.landmark_probe import REST_TOLERANCE, probe_targets

    with h5py.File(rendered_lift_file) as f:
        demos = sorted(f["data"])
        lengths = [len(f[f"data/{d}/actions"]) for d in demos]
    y = probe_targets(rendered_lift_file, demos)
    for start, n in zip(np.cumsum([0, *lengths[:-1]]), lengths):
        rest, pos = y["at_rest"][start:start + n], y["object"][start:start + n]
        k = int(rest.sum())
        assert k >= 1 and rest[:k].all() and not rest[k:].any()  # a prefix, never empty
        assert (np.linalg.norm(pos[:k] - pos[0], axis=1) < REST_TOLERANCE).all()
        assert k == n or np.linalg.norm(pos[k] - pos[0]) >= REST_TOLERANCE  # it ends where the object has moved


@pytest.mark.parametrize("follows", [True, False])
def test_following_scores_the_landmark_of_the_resting_object_once_it_is_carried(follows):
    from iris_vision.eval.landmark_probe import following
    from landmark.frames import Frames

    # two demos of 6 frames, the object starting at (0, 0) and at (-0.5, 0), carried from their 4th frame
    frames = Frames(images=np.zeros((12, 8, 8, 3), np.uint8), demo=np.repeat([0, 1], 6), start=np.array([0, 6]),
                    names=["demo_0", "demo_1"])
    path = np.array([[0.0, 0.0]] * 3 + [[0.5, 0.0], [0.5, 0.25], [0.5, 0.5]])  # each demo's motion from its start
    objects = np.concatenate([np.c_[path, np.zeros(6)], np.c_[path + [-0.5, 0.0], np.zeros(6)]])
    at_rest = np.tile(np.arange(6) < 3, 2)
    projection = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 0, 1.0]])  # normalised image (x, y) = world (x, y)
    start_spot = objects[frames.start[frames.demo], :2]
    on_object = objects[:, :2] if follows else start_spot  # landmark 0: on the object, or left on its start spot
    arm = objects[:, :2] + [0.0, 0.25]  # landmark 1: 0.25 away when carried (the gripper's), and at rest too
    codes = np.concatenate([on_object, arm], 1)
    fo = following(codes, objects, at_rest, frames, projection)
    assert fo.landmark == 0 and fo.at_rest_px == 0 and fo.carried_frames == 6
    # px = normalised distance x size / 2; left behind, per demo: 0.5, 0.56, 0.71 -> median 0.56 x 4
    assert fo.carried_px == pytest.approx(0.0 if follows else np.hypot(0.5, 0.25) * 4)
    assert fo.start_spot_px == pytest.approx(np.hypot(0.5, 0.25) * 4 if follows else 0.0)
    assert fo.carried_on_object == (1.0 if follows else 0.0)  # within half a pixel of the 8 px frame
    assert fo.nearest_carried_px == pytest.approx(0.0 if follows else 0.25 * 4)
    resting = following(codes[at_rest], objects[at_rest], at_rest[at_rest],
                        Frames(frames.images[at_rest], np.repeat([0, 1], 3), np.array([0, 3]), frames.names), projection)
    assert resting.carried_frames == 0 and np.isnan(resting.carried_px) and np.isnan(resting.nearest_carried_px)


def test_transport_pastes_target_features_at_target_landmarks_and_erases_source_ones():
    from landmark.model import LandmarkAutoencoder, ModelConfig

    model = LandmarkAutoencoder(ModelConfig(num_landmarks=1, width=4, transport=True, transport_std=0.1))
    target, source = torch.full((1, 4, 32, 32), 2.0), torch.full((1, 4, 32, 32), 1.0)
    at = pixel_centres(32)
    out = model.transported(target, source, at[[8, 8]].reshape(1, 1, 2), at[[24, 24]].reshape(1, 1, 2))
    assert out[0, :, 8, 8].allclose(torch.tensor(2.0), atol=0.01)  # the target's own features
    assert out[0, :, 24, 24].abs().max() < 0.01  # the source's landmark window is erased
    assert out[0, :, 0, 31].allclose(torch.tensor(1.0), atol=0.01)  # far from both: the source's features


def test_part_paste_draws_each_landmarks_source_appearance_at_its_target_place():
    from landmark.model import LandmarkAutoencoder, ModelConfig

    model = LandmarkAutoencoder(ModelConfig(num_landmarks=2, width=4, transport=True, transport_std=0.1, paste="parts"))
    source = torch.ones(1, 4, 32, 32)
    source[..., 20:29, 20:29] = 3.0  # what landmark 0 sits on in the source
    at = pixel_centres(32)
    source_landmarks = torch.stack([at[[24, 24]], at[[4, 4]]])[None]  # (x, y)
    landmarks = torch.stack([at[[8, 24]], at[[24, 8]]])[None]  # landmark 0 moved left, landmark 1 to the top right
    out = model.transported(None, source, landmarks, source_landmarks)
    assert out[0, :, 24, 8].allclose(torch.tensor(3.0), atol=0.1)  # landmark 0's appearance, at its new place
    assert out[0, :, 8, 24].allclose(torch.tensor(1.0), atol=0.1)  # landmark 1's
    assert out[0, :, 24, 24].abs().max() < 0.05  # where landmark 0 was: erased, nothing of the source left
    assert out[0, :, 0, 31].allclose(torch.tensor(1.0), atol=0.01)  # far from every window: the source's features
    # Two landmarks on one spot paste the mean of their parts, not the sum, as one window pastes one part.
    both_there = torch.stack([at[[8, 24]], at[[8, 24]]])[None]
    out = model.transported(None, source, both_there, source_landmarks)
    assert out[0, :, 24, 8].allclose(torch.tensor(2.0), atol=0.1)
    with pytest.raises(ValueError, match="model.paste: parts pastes into transport's windows"):
        ModelConfig(paste="parts")


def test_transport_forward_gives_each_frame_its_own_landmarks_and_features():
    from landmark.model import LandmarkAutoencoder, ModelConfig

    class FillLevel(torch.nn.Module):  # one landmark at (v, v) for a frame filled with v
        def forward(self, x: torch.Tensor) -> torch.Tensor:
            return x.mean((1, 2, 3))[:, None, None].expand(-1, 1, 2)

    model = LandmarkAutoencoder(ModelConfig(num_landmarks=1, width=4, transport=True)).eval()
    model.pose = FillLevel()
    seen = {}
    model.transported = lambda t, s, lt, ls: seen.update(t=t, s=s, lt=lt, ls=ls) or s
    target, source = torch.full((2, 3, 128, 128), 0.2), torch.full((2, 3, 128, 128), 0.7)
    landmarks, _ = model(target, source)
    assert landmarks.allclose(torch.tensor(0.2)) and seen["lt"].allclose(torch.tensor(0.2))
    assert seen["ls"].allclose(torch.tensor(0.7))
    assert seen["t"].allclose(model.appearance(target)) and seen["s"].allclose(model.appearance(source))
    model.cfg.paste = "parts"  # the source's parts are pasted: the target's appearance is not computed
    model(target, source)
    assert seen["t"] is None and seen["s"].allclose(model.appearance(source))


def test_a_transport_checkpoint_encodes_with_the_plain_pose_encoder(rendered_lift_file, tmp_path):
    from iris_vision.scripts import pretrain_landmarks

    assert pretrain_landmarks.main(["--dataset", str(rendered_lift_file), "--out", str(tmp_path), "--max-steps", "2",
                                    "--quiet", *TINY_FLAGS, "--set", "model.transport=true"]) == 0
    enc = LandmarkEncoder.load(tmp_path / "landmarks.ckpt")
    assert enc.cfg.transport
    with h5py.File(rendered_lift_file) as f:
        demo = sorted(f["data"])[0]
        frames = f[f"data/{demo}/obs"][[k for k in f[f"data/{demo}/obs"] if k.endswith("_image")][0]][:4]
    codes = enc(frames)
    assert codes.shape == (4, 32) and codes.abs().max() <= 1


def test_stillness_penalty_is_zero_for_moving_landmarks_and_positive_for_parked_ones():
    from landmark.losses import stillness

    g = torch.Generator().manual_seed(0)
    moving = torch.rand(32, 16, 2, generator=g) * 1.6 - 0.8  # spread over the frame
    assert stillness(moving, 0.05).item() == 0.0
    parked = moving.clone()
    parked[:, 3] = torch.tensor([0.2, -0.4]) + 0.001 * torch.randn(32, 2, generator=g)  # one landmark on a static spot
    assert stillness(parked, 0.05).item() > 0.9 / 16
    parked.requires_grad_(True)
    stillness(parked, 0.05).backward()
    assert parked.grad[:, 3].abs().sum() > 0 and parked.grad[:, :3].abs().sum() == 0  # only the parked one is pushed


def test_camera_null_takes_the_one_camera_the_dataset_has(rendered_lift_file, tmp_path):
    from iris_common.hdf5 import DatasetError
    from landmark.frames import only_camera

    assert only_camera(rendered_lift_file) == "frontview"
    two = tmp_path / "two_cameras.hdf5"
    with h5py.File(rendered_lift_file, "r") as src, h5py.File(two, "w") as dst:
        src.copy("data", dst)
        dst["data/demo_0/obs/agentview_image"] = src["data/demo_0/obs/frontview_image"][()]
    with pytest.raises(DatasetError, match="2 cameras"):
        only_camera(two)


@pytest.mark.parametrize("signum", ["SIGINT", "SIGTERM"])
def test_a_signal_stops_pretraining_at_a_step_its_rerun_resumes(tmp_path, signum):
    """SIGINT (Ctrl-C) or SIGTERM mid-pretraining: exit 130/143 with one line, last.ckpt saved at the step
    reached, finished checkpoints kept, no lock or half-written file; the same command resumes from it."""
    import signal
    import subprocess
    import sys

    from conftest import wait_for
    from iris_helpers import write_lines

    rng = np.random.default_rng(0)
    frames = write_lines(tmp_path / "frames.hdf5", lengths=(12, 10),
                         extra_obs={"frontview_image": lambda n: rng.integers(0, 256, (n, 32, 32, 3), dtype=np.uint8)})
    out = tmp_path / "landmarks"
    sets = ["data.image_size=32", "data.batch_size=4", "data.valid_frames=4", "data.gap=[1,3]", "model.width=8",
            "model.num_landmarks=4", "trainer.val_every_steps=1000000", "trainer.checkpoint_every_steps=2",
            "trainer.accelerator=cpu", "trainer.precision=32-true", "trainer.channels_last=false"]
    argv = ["--dataset", str(frames), "--out", str(out), "--quiet", *[a for s in sets for a in ("--set", s)]]
    proc = subprocess.Popen([sys.executable, str(ROOT / "scripts" / "pretrain_landmarks.py"), *argv, "--max-steps", "1000000"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_for(lambda: (out / "checkpoints" / "step_000002.ckpt").exists(), 300, "the first checkpoint", proc)
        proc.send_signal(getattr(signal, signum))
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 128 + getattr(signal, signum), err
    assert f"interrupted by {signum}" in err and "Traceback" not in err, err
    step = torch.load(out / "checkpoints" / "last.ckpt", weights_only=True)["global_step"]
    assert 2 <= step < 1_000_000 and not (out / "landmarks.ckpt").exists()
    assert torch.load(out / "checkpoints" / "step_000002.ckpt", weights_only=True)["global_step"] == 2
    assert not (tmp_path / "landmarks.lock").exists()
    assert not [p for p in out.rglob("*") if p.name.endswith((".tmp", ".partial"))]
    from iris_vision.scripts import pretrain_landmarks

    assert pretrain_landmarks.main([*argv, "--max-steps", str(step + 2)]) == 0
    assert torch.load(out / "landmarks.ckpt", weights_only=True)["global_step"] == step + 2
    assert (out / "logs" / "version_1").exists()  # a second start of the same run, not a fresh one
