"""Bad inputs end in one clear line, `error: <file>: <demo>: '<key>': <problem>; fix: <fix>`, exit
status 2, the input untouched and nothing under the output's name. One test per class of bad input;
each bad file is a tiny real one (the project's own writer, or the session's Lift files) edited with h5py.
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import h5py

# Imported before anything renders in this process (render_images --workers 1 renders here): importing
# lightning pulls in triton, which crashes once an EGL context exists in the process.
import lightning  # noqa: F401
import numpy as np
import pytest
import torch

from iris_common.files import lock_path, output_lock, partial_path
from iris_vision.scripts import (
    camera_geometry,
    collect_demos,
    contact_sheet,
    dataset_info,
    encode_landmarks,
    evaluate,
    pretrain_landmarks,
    probe_landmarks,
    render_images,
    run_experiment,
    train_iris,
)

from conftest import ROOT, assert_same, contents, sha256
from iris_helpers import write_lines

# Pretraining small enough for a second or two: 4 landmarks of a narrow network, 2 steps.
LANDMARK_TINY = ["data.image_size=32", "data.batch_size=4", "data.valid_frames=4", "data.gap=[1,3]", "model.width=8",
                 "model.num_landmarks=4", "trainer.max_steps=2", "trainer.val_every_steps=2", "trainer.checkpoint_every_steps=2",
                 "trainer.accelerator=cpu", "trainer.precision=32-true", "trainer.channels_last=false"]
TRAIN_TINY = ["--algo", "bc", "--max-steps", "2", "--quiet", "--set", "algo.actor.hidden=[16]", "--set", "train.batch_size=8",
              "--set", "train.precision=32-true"]


def flags(items: list[str]) -> list[str]:
    return [flag for item in items for flag in ("--set", item)]


def edited(src: Path, dst: Path, edit: Callable[[h5py.File], object]) -> Path:
    """A copy of a real file with one thing broken by `edit`."""
    shutil.copy(src, dst)
    with h5py.File(dst, "r+") as f:
        edit(f)
    return dst


def replace(f: h5py.File, key: str, value: np.ndarray) -> None:
    del f[key]
    f[key] = value


def error_line(err: str) -> str:
    """The one `error:` line a script printed (robosuite's log lines aside), with no traceback."""
    assert "Traceback" not in err, err
    lines = [line for line in err.splitlines() if line.startswith("error: ")]
    assert len(lines) == 1, err
    assert "; fix: " in lines[0], lines[0]
    return lines[0]


def refused(main: Callable[[list[str]], int], argv: list[str], capsys, inputs: list[Path], final: Path | None) -> str:
    """`main(argv)` exits 2 with one error line, leaves `inputs` as they were and writes nothing at
    `final` (nor final.partial); returns the line."""
    before = [sha256(p) for p in inputs]
    assert main(argv) == 2
    line = error_line(capsys.readouterr().err)
    assert [sha256(p) for p in inputs] == before, "an input was modified"
    if final is not None:
        assert not final.exists() and not partial_path(final).exists()
    return line


def cut_demo(f: h5py.File, name: str, steps: int) -> None:
    """Keep the first `steps` steps of every per-step array of a demo (and its counts consistent)."""
    g = f["data"][name]
    arrays: dict[str, np.ndarray] = {}
    g.visititems(lambda key, obj: arrays.update({key: obj[()][:steps]}) if isinstance(obj, h5py.Dataset) else None)
    for key, value in arrays.items():
        replace(g, key, value)
    g.attrs["num_samples"] = steps
    f["data"].attrs["total"] = sum(len(f["data"][d]["actions"]) for d in f["data"])


@pytest.fixture
def lines(tmp_path) -> Path:
    return write_lines(tmp_path / "lines.hdf5", lengths=(10, 8))


def frames_file(path: Path, lengths: tuple[int, ...] = (12, 10)) -> Path:
    rng = np.random.default_rng(0)
    image = {"frontview_image": lambda n: rng.integers(0, 256, (n, 32, 32, 3), dtype=np.uint8)}
    return write_lines(path, lengths=lengths, extra_obs=image)


# --- too little data -------------------------------------------------------------------------------
def test_too_little_data_is_refused_rather_than_trained_on(lines, tmp_path, capsys):
    zero = edited(lines, tmp_path / "zero.hdf5", lambda f: cut_demo(f, "demo_1", 0))
    line = refused(train_iris.main, ["--dataset", str(zero), "--out", str(tmp_path / "a"), *TRAIN_TINY], capsys, [zero],
                   tmp_path / "a" / "policy.ckpt")
    assert f"error: {zero}: demo_1: 'actions': has 0 steps" in line

    # IRIS's window is T=10 steps: with every demo shorter, no window holds a real goal T steps ahead.
    short = edited(lines, tmp_path / "short.hdf5", lambda f: [cut_demo(f, d, 2) for d in ("demo_0", "demo_1")])
    line = refused(train_iris.main, ["--dataset", str(short), "--out", str(tmp_path / "b"), "--algo", "iris", "--max-steps", "2",
                                     "--quiet"], capsys, [short], tmp_path / "b" / "policy.ckpt")
    assert "every demo of the split is shorter than the window T=10 (the longest has 2 steps)" in line

    # 22 frames, batches of 32 (the config's): not one training batch, so no step would be trained.
    few = frames_file(tmp_path / "few.hdf5", lengths=(12, 10))
    out = tmp_path / "landmarks"
    argv = ["--dataset", str(few), "--out", str(out), "--quiet", *flags([*LANDMARK_TINY, "data.batch_size=32"])]
    line = refused(pretrain_landmarks.main, argv, capsys, [few], out / "landmarks.ckpt")
    assert "the training split (2 demos) has 22 frames, fewer than one batch of 32" in line


# --- NaN and inf -------------------------------------------------------------------------------------
@pytest.mark.parametrize("key", ["rewards", "dones", "states", "obs/agent_pos"])
def test_nan_or_inf_in_any_array_a_stage_reads_is_refused(lines, tmp_path, capsys, key):
    def poison(f: h5py.File) -> None:
        values = f[f"data/demo_1/{key}"][()].astype(np.float64)  # dones are stored as integers: NaN needs a float
        values[3] = np.inf if key.startswith("obs") else np.nan
        replace(f, f"data/demo_1/{key}", values)

    bad = edited(lines, tmp_path / "bad.hdf5", poison)
    line = refused(train_iris.main, ["--dataset", str(bad), "--out", str(tmp_path / "run"), *TRAIN_TINY], capsys, [bad],
                   tmp_path / "run" / "policy.ckpt")
    assert f"error: {bad}: demo_1: '{key}': contains NaN or inf (first at step 3)" in line


# --- actions the environment cannot take -------------------------------------------------------------
def test_an_action_width_the_environment_does_not_take_is_refused_when_training_starts(random_lift_file, tmp_path, capsys):
    narrow = edited(random_lift_file, tmp_path / "narrow.hdf5",
                    lambda f: [replace(f, f"data/{d}/actions", f[f"data/{d}/actions"][:, :5]) for d in ("demo_0", "demo_1")])
    out = tmp_path / "run"
    line = refused(train_iris.main, ["--dataset", str(narrow), "--out", str(out), "--filter-key", "none", *TRAIN_TINY], capsys,
                   [narrow], out / "policy.ckpt")
    assert f"error: {narrow}: 'actions': actions are 5 wide, but the environment env_args names (Lift" in line
    assert "takes 7" in line
    assert not (out / "config.yaml").exists()  # refused before the run began


# --- env_args, model and states that do not fit together --------------------------------------------
def _env_args(f: h5py.File, edit: Callable[[dict], None]) -> None:
    env_args = json.loads(f["data"].attrs["env_args"])
    edit(env_args)
    f["data"].attrs["env_args"] = json.dumps(env_args)


BROKEN_SCENES = {
    "unknown env": (lambda f: _env_args(f, lambda a: a.update(env_name="Lifft")),
                    "'data.attrs/env_args': env_args names environment 'Lifft', which robosuite"),
    "unknown robot": (lambda f: _env_args(f, lambda a: a["env_kwargs"].update(robots=["Pandaa"])),
                      "'data.attrs/env_args': env_args names robot 'Pandaa', which robosuite"),
    "model does not compile": (lambda f: f["data/demo_0"].attrs.__setitem__("model_file", "<mujoco><worldbody></world></mujoco>"),
                               "demo_0: 'attrs/model_file': does not compile (ParseError"),
    "states of another model": (lambda f: replace(f, "data/demo_0/states", f["data/demo_0/states"][:, :-2]),
                                "demo_0: 'states': rows are 30 wide, but the model's flattened state [time, qpos, qvel] has 32"),
}


def test_env_args_models_and_states_that_do_not_fit_are_refused(random_lift_file, tmp_path, capsys):
    for case, (edit, expected) in BROKEN_SCENES.items():
        bad = edited(random_lift_file, tmp_path / "bad.hdf5", edit)
        out = tmp_path / "frames.hdf5"
        line = refused(render_images.main, ["--dataset", str(bad), "--out", str(out), "--workers", "1", "--quiet"], capsys,
                       [bad], out)
        assert line.startswith(f"error: {bad}: ") and expected in line, (case, line)


# --- frames turned over, or floats -------------------------------------------------------------------
@pytest.fixture(scope="module")
def encoder_ckpt(rendered_lift_file, tmp_path_factory) -> Path:
    """A landmark checkpoint for 128 px frontview frames (two steps of training on the rendered Lift file)."""
    out = tmp_path_factory.mktemp("landmarks")
    assert pretrain_landmarks.main(["--dataset", str(rendered_lift_file), "--out", str(out), "--quiet",
                                    *flags([*LANDMARK_TINY, "data.image_size=128"])]) == 0
    return out / "landmarks.ckpt"


def _frames(f: h5py.File, turn: Callable[[np.ndarray], np.ndarray]) -> None:
    for name in f["data"]:
        for sub in ("obs", "next_obs"):
            key = f"data/{name}/{sub}/frontview_image"
            if key in f:
                replace(f, key, turn(f[key][()]))


def test_frames_upside_down_or_float_are_refused_by_pretraining_and_encoding(rendered_lift_file, encoder_ckpt, tmp_path, capsys):
    flipped = edited(rendered_lift_file, tmp_path / "flipped.hdf5", lambda f: _frames(f, lambda x: x[:, ::-1]))
    floats = edited(rendered_lift_file, tmp_path / "floats.hdf5", lambda f: _frames(f, lambda x: x.astype(np.float32)))
    for bad, expected in ((flipped, "demo_0: 'obs/frontview_image': frames are stored upside down"),
                          (floats, "demo_0: 'obs/frontview_image': frames are float32, not uint8")):
        out = tmp_path / f"{bad.stem}_landmarks"
        line = refused(pretrain_landmarks.main, ["--dataset", str(bad), "--out", str(out), "--quiet",
                                                 *flags([*LANDMARK_TINY, "data.image_size=128"])], capsys, [bad],
                       out / "landmarks.ckpt")
        assert line.startswith(f"error: {bad}: demo_0: 'obs/frontview_image': ")
        assert "upside down" in line if bad == flipped else "is float32 (12, 128, 128, 3), not uint8" in line
        out = tmp_path / f"{bad.stem}_encoded.hdf5"
        line = refused(encode_landmarks.main, ["--ckpt", str(encoder_ckpt), "--dataset", str(bad), "--out", str(out),
                                               "--device", "cpu", "--quiet"], capsys, [bad], out)
        assert f"error: {bad}: {expected}" in line
        # Encoding inside training (train_iris --landmark-ckpt): the same checks.
        out = tmp_path / f"{bad.stem}_run"
        line = refused(train_iris.main, ["--obs", "image", "--landmark-ckpt", str(encoder_ckpt), "--dataset", str(bad),
                                         "--filter-key", "none", "--out", str(out), *TRAIN_TINY], capsys, [bad],
                       out / "policy.ckpt")
        assert f"error: {bad}: {expected}" in line
    # The encoder itself refuses float frames in 0-255, whichever path hands them over.
    from landmark import LandmarkEncoder

    with pytest.raises(ValueError, match="float frames with values up to 2"):
        LandmarkEncoder.load(encoder_ckpt)(torch.full((1, 128, 128, 3), 200.0))


# --- a damaged chunk ---------------------------------------------------------------------------------
def damage_chunk(path: Path, key: str, frame: int = 0) -> Path:
    """Overwrite the middle of the compressed chunk holding row `frame` of `key` with zeros, as a bad
    disk or an interrupted copy would: the file opens, and only reading that chunk fails."""
    with h5py.File(path, "r") as f:
        chunk = f[key].id.get_chunk_info_by_coord((frame,) + (0,) * (f[key].ndim - 1))
    with open(path, "r+b") as fh:
        fh.seek(chunk.byte_offset + chunk.size // 2)
        fh.write(bytes(64))
    return path


def compressed(f: h5py.File, key: str) -> None:
    """Store `key` chunked and gzip'd (as robomimic's --compress does), so that it has chunks to damage."""
    value = f[key][()]
    del f[key]
    f.create_dataset(key, data=value, chunks=(1, *value.shape[1:]), compression="gzip")


def test_a_damaged_chunk_is_named_by_every_tool_that_reads_it(rendered_lift_file, encoder_ckpt, lines, tmp_path, capsys):
    """Frames: every tool that reads them (or, rendering, copies them on) names file, demo and key, and
    says the file is damaged; the first frame (the orientation check's) and a later one alike."""
    for demo, frame in (("demo_0", 0), ("demo_1", 5)):
        key = f"data/{demo}/obs/frontview_image"
        bad = damage_chunk(Path(shutil.copy(rendered_lift_file, tmp_path / f"bad_{demo}.hdf5")), key, frame)
        expected = f"error: {bad}: {demo}: 'obs/frontview_image': cannot be read ("
        fix = "; fix: the file is damaged: re-render it (scripts/render_images.py), or copy it again"
        tiny = flags([*LANDMARK_TINY, "data.image_size=128"])
        runs = {
            "pretrain": (pretrain_landmarks.main, ["--dataset", str(bad), "--out", str(tmp_path / f"l_{demo}"), "--quiet", *tiny],
                         tmp_path / f"l_{demo}" / "landmarks.ckpt"),
            "encode": (encode_landmarks.main, ["--ckpt", str(encoder_ckpt), "--dataset", str(bad), "--out",
                                               str(tmp_path / f"e_{demo}.hdf5"), "--device", "cpu", "--quiet"],
                       tmp_path / f"e_{demo}.hdf5"),
            "probe": (probe_landmarks.main, ["--ckpt", str(encoder_ckpt), "--dataset", str(bad), "--out",
                                             str(tmp_path / f"p_{demo}.md"), "--quiet"], tmp_path / f"p_{demo}.md"),
            "train": (train_iris.main, ["--obs", "image", "--landmark-ckpt", str(encoder_ckpt), "--dataset", str(bad),
                                        "--filter-key", "none", "--out", str(tmp_path / f"t_{demo}"), *TRAIN_TINY],
                      tmp_path / f"t_{demo}" / "policy.ckpt"),
            # Another camera's frames: the damaged ones would be copied into the output as they are.
            "render": (render_images.main, ["--dataset", str(bad), "--out", str(tmp_path / f"r_{demo}.hdf5"), "--camera",
                                            "agentview", "--size", "32", "--workers", "1", "--quiet"],
                       tmp_path / f"r_{demo}.hdf5"),
        }
        if frame == 0:  # the sheet shows first, middle and last frames
            runs["contact sheet"] = (contact_sheet.main, ["--dataset", str(bad), "--out", str(tmp_path / "sheet.png")],
                                     tmp_path / "sheet.png")
        for tool, (main, argv, final) in runs.items():
            line = refused(main, argv, capsys, [bad, encoder_ckpt], final)
            assert line.startswith(expected) and line.endswith(fix), (tool, line)

    # Any other array, where a file stores it compressed: named by the checks every tool's reader runs.
    bad = edited(lines, tmp_path / "lowdim.hdf5", lambda f: compressed(f, "data/demo_1/obs/agent_pos"))
    damage_chunk(bad, "data/demo_1/obs/agent_pos", 3)
    expected = f"error: {bad}: demo_1: 'obs/agent_pos': cannot be read ("
    fix = "; fix: the file is damaged: re-create it, or copy it again"
    for tool, (main, argv, final) in {
        "train": (train_iris.main, ["--dataset", str(bad), "--out", str(tmp_path / "t_lowdim"), *TRAIN_TINY],
                  tmp_path / "t_lowdim" / "policy.ckpt"),
        "info": (dataset_info.main, ["--dataset", str(bad), "--out-dir", str(tmp_path / "info")],
                 tmp_path / "info" / "lowdim_lengths.png"),
    }.items():
        line = refused(main, argv, capsys, [bad], final)
        assert line.startswith(expected) and line.endswith(fix), (tool, line)


def test_camera_geometry_reads_its_dataset_as_every_tool_does(random_lift_file, tmp_path, capsys):
    """The diagnostic script opens its file through the same checks: a missing file or NaN states are one line."""
    missing = tmp_path / "nosuch.hdf5"
    assert refused(camera_geometry.main, ["--dataset", str(missing)], capsys, [], None) == \
        f"error: {missing}: no such file; fix: check the path"

    def poison(f: h5py.File) -> None:
        states = f["data/demo_1/states"][()]
        states[2, 3] = np.nan
        replace(f, "data/demo_1/states", states)

    bad = edited(random_lift_file, tmp_path / "nan.hdf5", poison)
    line = refused(camera_geometry.main, ["--dataset", str(bad)], capsys, [bad], None)
    assert line.startswith(f"error: {bad}: demo_1: 'states': contains NaN or inf (first at step 2)")


# Runs a script's main with a SIGTERM sent to itself from inside the work (`lib.<function>`, patched).
SIGNALLED = """
import os, signal, sys
import importlib
script, lib = importlib.import_module({script!r}), importlib.import_module({lib!r})
real = getattr(lib, {function!r})
def signalled(*args, **kwargs):
    os.kill(os.getpid(), signal.SIGTERM)
    return real(*args, **kwargs)
setattr(lib, {function!r}, signalled)
sys.exit(script.main(sys.argv[1:]))
"""


def test_sigterm_mid_encoding_or_probing_exits_143_leaving_nothing_half_written(rendered_lift_file, encoder_ckpt, tmp_path):
    """The single-process tools that take minutes on a real dataset: SIGTERM ends them with status 143
    and one line, with no OUT, no OUT.partial and no OUT.lock left (before: killed outright, both left)."""
    runs = {"encode": ("iris_vision.scripts.encode_landmarks", "iris_vision.datasets.encode_landmarks", "_encode",
                       tmp_path / "encoded.hdf5",
                       ["--ckpt", str(encoder_ckpt), "--dataset", str(rendered_lift_file), "--device", "cpu", "--quiet"]),
            "probe": ("iris_vision.scripts.probe_landmarks", "iris_vision.eval.landmark_probe", "probe_targets",
                      tmp_path / "probe.md",
                      ["--ckpt", str(encoder_ckpt), "--dataset", str(rendered_lift_file), "--quiet"])}
    for tool, (script, lib, function, out, argv) in runs.items():
        code = SIGNALLED.format(script=script, lib=lib, function=function)
        result = subprocess.run([sys.executable, "-c", code, *argv, "--out", str(out)], capture_output=True, text=True,
                                timeout=300, env={**os.environ, "OMP_NUM_THREADS": "1"})
        assert result.returncode == 143, (tool, result.returncode, result.stderr[-2000:])
        assert "interrupted by SIGTERM" in result.stderr and "Traceback" not in result.stderr, result.stderr
        assert not out.exists() and not partial_path(out).exists() and not lock_path(out).exists(), tool


# --- outputs: never overwritten, never shared, never left half-written -------------------------------
def test_outputs_are_never_overwritten_shared_or_left_half_written(random_lift_file, lines, tmp_path, capsys):
    render = ["--dataset", str(random_lift_file), "--workers", "1", "--quiet"]
    existing = tmp_path / "existing.hdf5"
    existing.write_text("an earlier result")
    line = refused(render_images.main, [*render, "--out", str(existing)], capsys, [random_lift_file, existing], None)
    assert f"error: {existing}: already exists" in line
    assert f"error: {tmp_path}: is a directory" in refused(render_images.main, [*render, "--out", str(tmp_path)], capsys,
                                                           [random_lift_file], None)
    line = refused(render_images.main, [*render, "--out", str(random_lift_file)], capsys, [random_lift_file], None)
    assert "is also an input of this command" in line
    line = refused(train_iris.main, ["--dataset", str(lines), "--out", str(lines), *TRAIN_TINY], capsys, [lines], None)
    assert "is also an input of this command" in line

    # Two runs on one --out: the second stops at once, naming the first's pid (here, this process).
    out = tmp_path / "frames.hdf5"
    with output_lock(out):
        line = refused(render_images.main, [*render, "--out", str(out)], capsys, [random_lift_file], out)
        assert f"is being written by another run (pid {os.getpid()}" in line
        run = tmp_path / "run"
        with output_lock(run):
            line = refused(train_iris.main, ["--dataset", str(lines), "--out", str(run), *TRAIN_TINY], capsys, [lines],
                           run / "policy.ckpt")
            assert f"error: {run}: is being written by another run (pid {os.getpid()}" in line
    assert not lock_path(out).exists()
    # A lock file left by a run that died (kill -9: its flock died with it) is taken over, not obeyed.
    lock_path(run).write_text("999999999\n")
    assert train_iris.main(["--dataset", str(lines), "--out", str(run), *TRAIN_TINY]) == 0
    assert not lock_path(run).exists()

    # A disk that takes no more (here a file-size limit; a full disk is checked alike): one line, no
    # crash, and no .partial or temporary file left. In a process of its own, so the limit binds only
    # there; 300 kB leaves room for MuJoCo's own temporary model file, not for a demo's frames.
    # The simplified-mesh cache is filled first, as any earlier render on the machine would have: on a fresh
    # one the limit would otherwise stop its first mesh file, not the output this checks.
    assert render_images.main([*render, "--out", str(tmp_path / "warm.hdf5")]) == 0
    limited = tmp_path / "limited.hdf5"
    result = subprocess.run([sys.executable, str(ROOT / "scripts" / "render_images.py"), *render, "--out", str(limited)],
                            capture_output=True, text=True, timeout=300, env={**os.environ, "OMP_NUM_THREADS": "1"},
                            preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (300_000, 300_000)))
    assert result.returncode == 2, result.stderr
    line = error_line(result.stderr)
    assert "over the file-size limit of 0.3 MB" in line and "ulimit -f" in line
    assert not limited.exists() and not partial_path(limited).exists()
    assert not [p for p in tmp_path.rglob("*") if p.name.endswith((".tmp", ".partial"))]


def test_the_probe_sheet_and_info_outputs_are_checked_as_every_output_is(rendered_lift_file, encoder_ckpt, tmp_path, capsys):
    """probe_landmarks --out, contact_sheet --out and dataset_info --out-dir: refused before any work when
    they name an existing file, a directory or an input, or are being written by another run; a disk
    that takes no more is one line, with no .partial left."""
    existing = tmp_path / "existing.md"
    existing.write_text("an earlier result")
    tools = {
        "probe": (probe_landmarks.main, ["--ckpt", str(encoder_ckpt), "--dataset", str(rendered_lift_file), "--quiet"],
                  [rendered_lift_file, encoder_ckpt]),
        "sheet": (contact_sheet.main, ["--dataset", str(rendered_lift_file)], [rendered_lift_file]),
    }
    for tool, (main, argv, inputs) in tools.items():
        line = refused(main, [*argv, "--out", str(existing)], capsys, [*inputs, existing], None)
        assert f"error: {existing}: already exists" in line, (tool, line)
        line = refused(main, [*argv, "--out", str(tmp_path)], capsys, inputs, None)
        assert f"error: {tmp_path}: is a directory" in line, (tool, line)
        for source in inputs:
            line = refused(main, [*argv, "--out", str(source)], capsys, inputs, None)
            assert "is also an input of this command" in line, (tool, line)
        out = tmp_path / f"{tool}.out"
        with output_lock(out):
            line = refused(main, [*argv, "--out", str(out)], capsys, inputs, out)
            assert f"is being written by another run (pid {os.getpid()}" in line, (tool, line)
    # A filter key asked for by name must exist: before, the probe quietly held out every tenth demo instead.
    out = tmp_path / "probe.md"
    line = refused(probe_landmarks.main, [*tools["probe"][1], "--out", str(out), "--valid-key", "vaild"], capsys,
                   [rendered_lift_file, encoder_ckpt], out)
    assert line.startswith(f"error: {rendered_lift_file}: 'mask': has no mask/vaild (its filter keys: ['train', 'valid'])")
    # The probe's default output, probe.md beside the checkpoint, is not overwritten either.
    probe_md = encoder_ckpt.with_name("probe.md")
    probe_md.write_text("an earlier probe")
    try:
        line = refused(probe_landmarks.main, tools["probe"][1], capsys, [rendered_lift_file, encoder_ckpt, probe_md], None)
        assert f"error: {probe_md}: already exists" in line
    finally:
        probe_md.unlink()
    line = refused(dataset_info.main, ["--dataset", str(rendered_lift_file), "--out-dir", str(existing)], capsys,
                   [rendered_lift_file, existing], None)
    assert f"error: {existing}: is a file, and --out names a run directory here" in line

    # A disk that takes no more: here a file-size limit of 10 kB, in a process of its own.
    sheet = tmp_path / "sheet.png"
    result = subprocess.run([sys.executable, str(ROOT / "scripts" / "contact_sheet.py"), "--dataset", str(rendered_lift_file),
                             "--out", str(sheet)], capture_output=True, text=True, timeout=300,
                            preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (10_000, 10_000)))
    assert result.returncode == 2, result.stderr
    assert f"error: {sheet}: could not be written: File too large" in error_line(result.stderr)
    assert not sheet.exists() and not partial_path(sheet).exists()


def test_evaluations_and_experiments_are_written_by_one_run_at_a_time(lines, tmp_path, capsys):
    """evaluate.py --out and run_experiment.py --out as every other output: a second run stops at once,
    naming the first's pid; a file where a directory is meant is refused before any work."""
    run = tmp_path / "run"
    assert train_iris.main(["--dataset", str(lines), "--out", str(run), *TRAIN_TINY]) == 0
    policy = run / "policy.ckpt"
    out = tmp_path / "eval"
    argv = ["--ckpt", str(policy), "--episodes", "1", "--workers", "0", "--quiet", "--out", str(out)]
    with output_lock(out):
        line = refused(evaluate.main, argv, capsys, [policy], out / "metrics.json")
        assert f"error: {out}: is being written by another run (pid {os.getpid()}" in line
    config = tmp_path / "experiment.yaml"
    config.write_text(f"name: one\ndataset: {lines}\nalgos: [bc]\nseeds: [0]\nsubsets: [train]\n")
    exp = tmp_path / "exp"
    with output_lock(exp):
        line = refused(run_experiment.main, ["--config", str(config), "--out", str(exp), "--quiet"], capsys, [lines],
                       exp / "report.md")
        assert f"error: {exp}: is being written by another run (pid {os.getpid()}" in line
    assert not (exp / "experiment.yaml").exists()  # refused before anything was written
    line = refused(run_experiment.main, ["--config", str(config), "--out", str(policy), "--quiet"], capsys, [lines, policy],
                   None)
    assert f"error: {policy}: is a file, and --out names a run directory here" in line


def test_a_disk_that_refuses_a_pretraining_checkpoint_leaves_no_half_written_one(tmp_path):
    """Pretraining's checkpoints are written under a temporary name: a file-size limit (a full disk alike)
    that stops one is one line naming it and the fix, with no truncated step_*.ckpt or last.ckpt (which
    the rerun would refuse to resume from) and no .partial; the rerun without the limit then trains."""
    frames = frames_file(tmp_path / "frames.hdf5")
    out = tmp_path / "landmarks"
    argv = [sys.executable, str(ROOT / "scripts" / "pretrain_landmarks.py"), "--dataset", str(frames), "--out", str(out),
            "--quiet", *flags(LANDMARK_TINY)]
    # 100 kB: the config, logs and pictures fit, a checkpoint (about 0.5 MB) does not.
    result = subprocess.run(argv, capture_output=True, text=True, timeout=300, env={**os.environ, "OMP_NUM_THREADS": "1"},
                            preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (100_000, 100_000)))
    assert result.returncode == 2, result.stderr
    line = error_line(result.stderr)
    assert line.startswith(f"error: {out / 'checkpoints'}/") and "could not be written" in line and "ulimit -f" in line, line
    assert not list(out.rglob("*.ckpt")) and not [p for p in out.rglob("*") if p.name.endswith((".tmp", ".partial"))]
    assert pretrain_landmarks.main(argv[2:]) == 0
    assert torch.load(out / "landmarks.ckpt", weights_only=True)["global_step"] == 2


# --- resuming pretraining on something else ----------------------------------------------------------
def test_resuming_pretraining_on_another_dataset_or_config_is_refused(tmp_path, capsys):
    frames = frames_file(tmp_path / "frames.hdf5")
    out = tmp_path / "landmarks"
    argv = ["--dataset", str(frames), "--out", str(out), "--quiet", *flags(LANDMARK_TINY)]
    assert pretrain_landmarks.main(argv) == 0
    final = out / "landmarks.ckpt"
    before = sha256(final)
    last = out / "checkpoints" / "last.ckpt"
    line = refused(pretrain_landmarks.main, [*argv, "--set", "trainer.seed=1"], capsys, [frames, final], None)
    assert f"error: {last}: resuming with another config than the run's (trainer.seed: 0 -> 1)" in line
    other = Path(shutil.copy(frames, tmp_path / "other.hdf5"))
    line = refused(pretrain_landmarks.main, ["--dataset", str(other), *argv[2:]], capsys, [other, final], None)
    assert f"error: {last}: resuming would continue a run on another dataset ({frames}, now {other})" in line
    assert sha256(final) == before
    # What a resume may change: how long it trains.
    assert pretrain_landmarks.main([*argv, "--max-steps", "4"]) == 0
    assert torch.load(final, weights_only=True)["global_step"] == 4


# --- a failed run leaves nothing in the way of the corrected command ---------------------------------
def test_a_failed_render_does_not_block_the_corrected_command(random_lift_file, rendered_lift_file, tmp_path, capsys):
    with h5py.File(random_lift_file, "r") as f:
        model = f["data/demo_1"].attrs["model_file"]
    bad = edited(random_lift_file, tmp_path / "in.hdf5", lambda f: f["data/demo_1"].attrs.__setitem__("model_file", "<mujoco"))
    out = tmp_path / "frames.hdf5"
    argv = ["--dataset", str(bad), "--out", str(out), "--workers", "1", "--quiet"]
    assert "demo_1: 'attrs/model_file': does not compile" in refused(render_images.main, argv, capsys, [bad], out)
    assert sorted(p.name for p in (tmp_path / "frames.hdf5.parts").glob("*.h5")) == ["demo_0.h5"]  # rendered before the failure
    with h5py.File(bad, "r+") as f:  # the input corrected
        f["data/demo_1"].attrs["model_file"] = model
    assert render_images.main(argv) == 0
    assert_same(contents(out), contents(rendered_lift_file))
    # A run that failed before finishing any demo (a camera the model lacks) holds nothing to keep.
    out = tmp_path / "small.hdf5"
    assert "camera 'nosuchcam' is not in the model" in refused(render_images.main, [*argv[:2], "--out", str(out), "--camera",
                                                                                  "nosuchcam", *argv[4:]], capsys, [bad], out)
    assert render_images.main([*argv[:2], "--out", str(out), "--size", "32", *argv[4:]]) == 0


# --- command-line values that ask for nothing --------------------------------------------------------
def test_nonsense_command_line_values_are_refused(lines, tmp_path, capsys):
    out = tmp_path / "demos.hdf5"
    for count in ("0", "-3"):
        line = refused(collect_demos.main, ["--task", "lift", "--num-demos", count, "--out", str(out)], capsys, [], out)
        assert line == (f"error: --num-demos {count}: must be at least 1; fix: pass --num-demos 1 or more, "
                        "or leave it out for its default")
    line = refused(train_iris.main, ["--dataset", str(lines), "--out", str(tmp_path / "run"), "--max-steps", "0"], capsys,
                   [lines], tmp_path / "run" / "policy.ckpt")
    assert line.startswith("error: --max-steps 0: must be at least 1")
    # Config values by --set: a batch of 0 trained to exit 0 on no data; pretraining's was a traceback.
    line = refused(train_iris.main, ["--dataset", str(lines), "--out", str(tmp_path / "run"), *TRAIN_TINY, "--set",
                                     "train.batch_size=0"], capsys, [lines], tmp_path / "run" / "policy.ckpt")
    assert line.startswith("error: train.batch_size 0: must be a whole number, at least 1; fix: pass --set train.batch_size=N")
    frames = frames_file(tmp_path / "frames.hdf5")
    for setting in ("data.batch_size=0", "trainer.val_every_steps=-1"):
        line = refused(pretrain_landmarks.main, ["--dataset", str(frames), "--out", str(tmp_path / "landmarks"), "--quiet",
                                                 *flags([*LANDMARK_TINY, setting])], capsys, [frames],
                       tmp_path / "landmarks" / "landmarks.ckpt")
        assert line.startswith(f"error: {setting.replace('=', ' ')}: must be a whole number"), line
    for flag in ("--demos", "--per-demo"):
        line = refused(contact_sheet.main, ["--dataset", str(frames), "--out", str(tmp_path / "sheet.png"), flag, "0"],
                       capsys, [frames], tmp_path / "sheet.png")
        assert line.startswith(f"error: {flag} 0: must be at least 1")
    config = tmp_path / "experiment.yaml"
    config.write_text(f"name: typo\ndataset: {lines}\nalgos: [iris, irs]\nseeds: [0]\nsubsets: [train]\n")
    line = refused(run_experiment.main, ["--config", str(config), "--out", str(tmp_path / "exp"), "--quiet"], capsys, [lines],
                   tmp_path / "exp" / "report.md")
    assert line.startswith(f"error: {config}: 'algos': unknown algorithm 'irs'; fix: choose among ")


def test_a_picture_the_disk_refuses_is_an_error_not_a_truncated_file(tmp_path):
    """cv2.imwrite reports a failed write only by returning False: save_png raises, and leaves nothing."""
    code = f"""
import resource, signal
import numpy as np
from landmark.pictures import save_png
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
resource.setrlimit(resource.RLIMIT_FSIZE, (1000, 1000))
save_png({str(tmp_path / "noise.png")!r}, np.random.default_rng(0).integers(0, 256, (256, 256, 3), dtype=np.uint8))
"""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert result.returncode != 0 and "the picture could not be written" in result.stderr, result.stderr
    assert not list(tmp_path.iterdir())


def test_pretraining_refuses_filter_keys_the_file_lacks(rendered_lift_file, tmp_path, capsys):
    """A typo in data.train_key / data.valid_key would have trained on every tenth demo held out instead."""
    out = tmp_path / "lm"
    argv = ["--dataset", str(rendered_lift_file), "--out", str(out), "--quiet", *flags([*LANDMARK_TINY, "data.train_key=trian"])]
    line = refused(pretrain_landmarks.main, argv, capsys, [rendered_lift_file], out / "landmarks.ckpt")
    assert line.startswith(f"error: {rendered_lift_file}: 'mask': has no mask/trian (its filter keys: ['train', 'valid'])"), line


def test_every_program_refuses_through_cli_fail():
    """One form and status for a refusal: no program prints its own `error:` line; iris_vision.cli.fail does."""
    for path in sorted((ROOT / "iris_vision" / "scripts").glob("*.py")):
        assert '"error: ' not in path.read_text(), f"{path}: print the refusal with iris_vision.cli.fail"
