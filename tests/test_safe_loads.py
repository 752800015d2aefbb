"""Checkpoints are read weights-only, so a tampered file cannot run code; a damaged one is a one-line
error naming the file and the fix; an embedded landmark encoder must match its sha256, and the
encoder behind a dataset's landmarks is the only one a policy trained on them may embed."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from iris_common.config import apply_overrides, load_yaml
from iris_vision.algos import load_policy
from iris_vision.datasets.encode_landmarks import encode_dataset
from iris_vision.scripts import evaluate as evaluate_script
from iris_vision.scripts import pretrain_landmarks, train_iris
from iris_vision.training.callbacks import AtomicCheckpointIO
from iris_vision.training.run import train
from landmark.checkpoints import CheckpointError
from landmark.encoder import LandmarkEncoder
from landmark.train import pretrain

from conftest import ROOT, sha256
from iris_helpers import tiny_config, write_lines

# Landmark pretraining small enough to take about a second: 32 px random frames, 4 landmarks, 2 steps.
LANDMARK_TINY = ["data.image_size=32", "data.batch_size=4", "data.valid_frames=4", "data.gap=[1,3]", "model.width=8",
                 "model.num_landmarks=4", "trainer.max_steps=2", "trainer.val_every_steps=2", "trainer.checkpoint_every_steps=2",
                 "trainer.accelerator=cpu", "trainer.precision=32-true", "trainer.channels_last=false"]


class CreatesFile:
    """Unpickled, this calls open(path, "w"): the file appearing is the sign that the pickle ran."""

    def __init__(self, path: Path):
        self.path = str(path)

    def __reduce__(self):
        return (open, (self.path, "w"))


def booby_trap(real: Path, out: Path, marker: Path) -> Path:
    """A copy of a real checkpoint with a pickled call hidden in its hyper-parameters."""
    ckpt = torch.load(real, weights_only=True)
    ckpt["hyper_parameters"]["trap"] = CreatesFile(marker)
    torch.save(ckpt, out)
    return out


def truncate(path: Path) -> Path:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    return path


def one_error_line(err: str, path: Path) -> str:
    """The one line a script printed: 'error: <path>: ...; fix: ...'."""
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith(f"error: {path}: ") and "; fix: " in lines[0], lines[0]
    return lines[0]


def run_script(name: str, *args: str) -> subprocess.CompletedProcess:
    """A script in its own process, as a user runs it: the real exit status and stderr."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, str(ROOT / "scripts" / name), *args], check=False, capture_output=True,
                          text=True, env=env, cwd=ROOT, timeout=300)


# --- a low-dim run, and policy / last checkpoints rigged to run code ----------------------------
@pytest.fixture(scope="module")
def lines(tmp_path_factory):
    return write_lines(tmp_path_factory.mktemp("d") / "lines.hdf5", lengths=(20, 15))


@pytest.fixture(scope="module")
def run_dir(lines, tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "run"
    train(tiny_config("bc", max_steps=5), lines, out, progress=False)
    return out


def copy_run(run_dir: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(run_dir, tmp_path / "run"))


def test_a_policy_that_runs_code_is_refused_by_evaluate(run_dir, tmp_path):
    marker = tmp_path / "created_by_pickle"
    evil = booby_trap(run_dir / "policy.ckpt", tmp_path / "policy.ckpt", marker)
    r = run_script("evaluate.py", "--ckpt", str(evil), "--episodes", "1", "--workers", "0", "--out", str(tmp_path / "eval"),
                   "--quiet")
    assert not marker.exists()
    assert r.returncode == 2, r.stderr
    line = one_error_line(r.stderr, evil)
    assert "refused" in line and "io.open" in line and "nothing in the file was run" in line
    # The premise: loaded the old way (weights_only=False), this file does run code.
    torch.load(evil, weights_only=False)
    assert marker.exists()


def test_a_last_checkpoint_that_runs_code_is_refused_by_resume(run_dir, lines, tmp_path):
    run = copy_run(run_dir, tmp_path)
    marker = tmp_path / "created_by_pickle"
    last = run / "checkpoints" / "last.ckpt"
    booby_trap(run_dir / "checkpoints" / "last.ckpt", last, marker)
    r = run_script("train_iris.py", "--dataset", str(lines), "--out", str(run), "--resume", "--max-steps", "10", "--quiet")
    assert not marker.exists()
    assert r.returncode == 2, r.stderr
    assert "refused" in one_error_line(r.stderr, last)
    assert torch.load(run / "policy.ckpt", weights_only=True)["global_step"] == 5  # the run was left as it was


def test_lightning_reads_weights_only_whatever_it_is_asked(run_dir, tmp_path):
    marker = tmp_path / "created_by_pickle"
    evil = booby_trap(run_dir / "checkpoints" / "last.ckpt", tmp_path / "last.ckpt", marker)
    with pytest.raises(CheckpointError, match="refused"):
        AtomicCheckpointIO().load_checkpoint(evil, weights_only=False)  # what Trainer.fit(ckpt_path=...) calls
    assert not marker.exists()


def test_truncated_policy_and_last_checkpoints_are_one_line_errors(run_dir, lines, tmp_path, capsys):
    run = copy_run(run_dir, tmp_path)
    policy = truncate(run / "policy.ckpt")
    assert evaluate_script.main(["--ckpt", str(policy), "--out", str(tmp_path / "eval"), "--quiet"]) == 2
    line = one_error_line(capsys.readouterr().err, policy)
    assert "policy checkpoint is truncated or corrupt" in line and "scripts/train_iris.py" in line
    last = truncate(run / "checkpoints" / "last.ckpt")
    assert train_iris.main(["--dataset", str(lines), "--out", str(run), "--resume", "--max-steps", "10", "--quiet"]) == 2
    line = one_error_line(capsys.readouterr().err, last)
    assert "resume checkpoint is truncated or corrupt" in line and "step_<k>.ckpt" in line
    (run / "junk.ckpt").write_bytes(b"not a checkpoint at all")
    with pytest.raises(CheckpointError, match="junk.ckpt: policy checkpoint is truncated or corrupt"):
        load_policy(run / "junk.ckpt")


# --- landmark encoders: two real (tiny) ones, A and B, and a dataset encoded with A -------------
@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    rng = np.random.default_rng(0)
    image = {"frontview_image": lambda n: rng.integers(0, 256, (n, 32, 32, 3), dtype=np.uint8)}
    return write_lines(tmp_path_factory.mktemp("frames") / "frames.hdf5", lengths=(12, 10), extra_obs=image)


@pytest.fixture(scope="module")
def encoders(frames, tmp_path_factory):
    """(A, B): landmarks.ckpt of two pretraining runs (seeds 0 and 1), and A's run directory."""
    d = tmp_path_factory.mktemp("landmarks")
    cfg = apply_overrides(load_yaml(ROOT / "configs/landmark/lift.yaml"), LANDMARK_TINY)
    # A Path for the dataset: the checkpoint's hyper-parameters still load weights-only (saved as str).
    a = pretrain(cfg, Path(frames), d / "a", progress=False)
    b = pretrain(apply_overrides(cfg, ["trainer.seed=1"]), frames, d / "b", progress=False)
    assert sha256(a) != sha256(b)
    return a, b


@pytest.fixture(scope="module")
def encoded(encoders, frames, tmp_path_factory):
    """The frames with obs/landmarks by encoder A (the file records A's path and sha256)."""
    out = tmp_path_factory.mktemp("encoded") / "encoded.hdf5"
    encode_dataset(LandmarkEncoder.load(encoders[0]), frames, out, progress=False)
    return out


def test_landmark_checkpoints_truncated_are_one_line_errors(encoders, frames, tmp_path, capsys):
    a, _ = encoders
    with pytest.raises(CheckpointError, match="landmark checkpoint is truncated or corrupt.*fix: train one with"):
        LandmarkEncoder.load(truncate(Path(shutil.copy(a, tmp_path / "landmarks.ckpt"))))
    # Resuming pretraining from a damaged last.ckpt (Lightning's own load): the script says so in one line.
    run = Path(shutil.copytree(a.parent, tmp_path / "a"))
    last = truncate(run / "checkpoints" / "last.ckpt")
    flags = [flag for item in LANDMARK_TINY for flag in ("--set", item)]
    assert pretrain_landmarks.main(["--dataset", str(frames), "--out", str(run), "--max-steps", "4", "--quiet", *flags]) == 2
    assert "landmark resume checkpoint is truncated or corrupt" in one_error_line(capsys.readouterr().err, last)


def test_pretraining_resume_from_a_checkpoint_that_runs_code_is_refused(encoders, frames, tmp_path, capsys):
    run = Path(shutil.copytree(encoders[0].parent, tmp_path / "a"))
    marker = tmp_path / "created_by_pickle"
    last = booby_trap(encoders[0].parent / "checkpoints" / "last.ckpt", run / "checkpoints" / "last.ckpt", marker)
    flags = [flag for item in LANDMARK_TINY for flag in ("--set", item)]
    assert pretrain_landmarks.main(["--dataset", str(frames), "--out", str(run), "--max-steps", "4", "--quiet", *flags]) == 2
    assert not marker.exists()
    assert "refused" in one_error_line(capsys.readouterr().err, last)


def test_a_dataset_encoded_with_a_is_refused_with_landmark_ckpt_b(encoded, encoders, tmp_path, capsys):
    a, b = encoders
    argv = ["--obs", "image", "--dataset", str(encoded), "--algo", "bc", "--max-steps", "2", "--quiet",
            "--set", "train.batch_size=8", "--set", "train.precision=32-true"]
    assert train_iris.main([*argv, "--landmark-ckpt", str(b), "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err
    assert f"{encoded}: 'data.attrs/landmark_ckpt_sha256'" in err and sha256(a)[:12] in err and sha256(b)[:12] in err
    assert "fix: pass --landmark-ckpt with the encoder recorded" in err
    assert not (tmp_path / "b" / "config.yaml").exists()  # refused at the start: no run directory was begun
    # The encoder that made the landmarks is accepted, and the policy embeds exactly its bytes.
    assert train_iris.main([*argv, "--landmark-ckpt", str(a), "--out", str(tmp_path / "a")]) == 0
    blob = load_policy(tmp_path / "a" / "policy.ckpt").encoder_blob
    assert blob["sha256"] == sha256(a) and blob["bytes"] == a.read_bytes()


def test_an_encoder_replaced_after_encoding_is_not_embedded(encoders, frames, tmp_path):
    a, b = encoders
    lm = Path(shutil.copy(a, tmp_path / "landmarks.ckpt"))
    data = tmp_path / "encoded.hdf5"
    encode_dataset(LandmarkEncoder.load(lm), frames, data, progress=False)
    shutil.copy(b, lm)  # retrained at the same path: the dataset's landmarks are still A's
    with pytest.raises(CheckpointError, match="training landmarks were made by the encoder with sha256 " + sha256(a)[:12]):
        train(tiny_config("bc", max_steps=2, batch_size=8), data, tmp_path / "run", obs_mode="image", progress=False)


@pytest.fixture(scope="module")
def image_run(encoded, tmp_path_factory):
    """A bc run on A's stored landmarks: its policy embeds A (found at the path the dataset records)."""
    out = tmp_path_factory.mktemp("image_run") / "run"
    train(tiny_config("bc", max_steps=5, batch_size=8), encoded, out, obs_mode="image", progress=False)
    return out


def test_an_embedded_encoder_that_does_not_match_its_sha256_is_refused(image_run, encoded, tmp_path, capsys):
    policy = load_policy(image_run / "policy.ckpt")
    assert policy.encoder.code_dim == 8  # the intact file: its encoder loads and encodes
    ckpt = torch.load(image_run / "policy.ckpt", weights_only=True)
    data = bytearray(ckpt["landmark_encoder"]["bytes"])
    data[len(data) // 2] ^= 0xFF  # one flipped byte, the recorded sha256 left as it was
    ckpt["landmark_encoder"]["bytes"] = bytes(data)
    torch.save(ckpt, tmp_path / "policy.ckpt")
    with pytest.raises(CheckpointError, match="embedded landmark encoder .* does not match its recorded sha256"):
        load_policy(tmp_path / "policy.ckpt")
    assert evaluate_script.main(["--ckpt", str(tmp_path / "policy.ckpt"), "--out", str(tmp_path / "eval"), "--quiet"]) == 2
    assert "does not match its recorded sha256" in one_error_line(capsys.readouterr().err, tmp_path / "policy.ckpt")
    # The same blob in last.ckpt: resuming would put it into the policy, so the resume is refused.
    run = Path(shutil.copytree(image_run, tmp_path / "run"))
    last = run / "checkpoints" / "last.ckpt"
    resume_ckpt = torch.load(last, weights_only=True)
    resume_ckpt["landmark_encoder"] = ckpt["landmark_encoder"]
    torch.save(resume_ckpt, last)
    with pytest.raises(CheckpointError, match="does not match its recorded sha256"):
        train(yaml.safe_load((run / "config.yaml").read_text()), encoded, run, obs_mode="image", resume=True, progress=False)


def test_resuming_with_another_encoder_embedded_is_refused(image_run, encoded, encoders, tmp_path):
    _, b = encoders
    run = Path(shutil.copytree(image_run, tmp_path / "run"))
    last = run / "checkpoints" / "last.ckpt"
    ckpt = torch.load(last, weights_only=True)
    ckpt["landmark_encoder"] = {"path": str(b), "sha256": sha256(b), "bytes": b.read_bytes()}  # consistent, but B
    torch.save(ckpt, last)
    with pytest.raises(CheckpointError, match=f"embedded landmark encoder has sha256 {sha256(b)[:12]}"):
        train(yaml.safe_load((run / "config.yaml").read_text()), encoded, run, obs_mode="image", resume=True, progress=False)


def test_hyper_parameters_are_saved_as_plain_data(tmp_path):
    from dataclasses import dataclass

    from landmark.checkpoints import plain

    @dataclass
    class Part:
        where: Path

    got = plain({"a": Path("/x"), "b": (np.float32(1.5), np.arange(2)), "c": Part(Path("y")), "t": torch.ones(1)})
    assert got["a"] == "/x" and got["b"][0] == 1.5 and type(got["b"][0]) is float and got["b"][1] == [0, 1]
    assert got["c"] == {"where": "y"} and torch.equal(got["t"], torch.ones(1))
    torch.save(got, tmp_path / "h.ckpt")
    assert torch.load(tmp_path / "h.ckpt", weights_only=True)["c"] == {"where": "y"}
    with pytest.raises(TypeError, match=r"hyper_parameters\.f is a builtins\.function"):
        plain({"f": lambda: 0})

