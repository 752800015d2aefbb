"""scripts/render_images.py on a real 2-demo file: output, input untouched, next_obs, resume after kill -9."""

import json
import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from iris_vision.envs.robosuite_env import RobosuiteEnv
from iris_vision.render.renderer import NOISE_THRESHOLD, CorruptFrameError, RenderSpec, SceneRenderer, frame_noise

from conftest import ROOT, assert_same, contents

SCRIPT = str(ROOT / "scripts" / "render_images.py")


def test_output_has_upright_frames_and_everything_else(random_lift_file, rendered_lift_file):
    with h5py.File(random_lift_file, "r") as fin, h5py.File(rendered_lift_file, "r") as fout:
        for name in ("demo_0", "demo_1"):
            frames = fout[f"data/{name}/obs/frontview_image"]
            n = len(fin[f"data/{name}/actions"])
            assert frames.shape == (n, 128, 128, 3) and frames.dtype == np.uint8
            assert frames[0][:20].mean() > frames[0][-20:].mean()  # wall on top, floor at the bottom
            assert max(frame_noise(f) for f in frames[()]) < NOISE_THRESHOLD
            assert not np.array_equal(frames[0], frames[-1]), "the arm moved; frames must differ"
            for key in fin[f"data/{name}/obs"]:
                assert np.array_equal(fin[f"data/{name}/obs/{key}"][()], fout[f"data/{name}/obs/{key}"][()])
            assert fin[f"data/{name}"].attrs["model_file"] == fout[f"data/{name}"].attrs["model_file"]
        assert fout["data"].attrs["env_args"] == fin["data"].attrs["env_args"]
        assert list(fout["mask/valid"][()]) == [b"demo_1"]
        assert "render_spec" in fout["data"].attrs


def test_next_obs_images_and_second_render_matches(random_lift_file, rendered_lift_file, tmp_path):
    """Our files have next_obs, so frames get next_obs images: obs shifted by one, the last rendered
    from the demo's final_state; a file without final_state (robomimic's) gets the last action replayed."""
    from iris_vision.scripts import render_images

    with h5py.File(rendered_lift_file, "r") as f, h5py.File(random_lift_file, "r") as src:
        obs = f["data/demo_0/obs/frontview_image"][()]
        nxt = f["data/demo_0/next_obs/frontview_image"][()]
        assert np.array_equal(nxt[:-1], obs[1:])
        assert not np.array_equal(nxt[-1], obs[-1])
        final_state, model_file = src["data/demo_0"].attrs["final_state"], src["data/demo_0"].attrs["model_file"]
        env_args, spec = json.loads(src["data"].attrs["env_args"]), RenderSpec(**json.loads(f["data"].attrs["render_spec"]))
    env = RobosuiteEnv(env_args, render=spec)
    env.reset_to(model_file, final_state)
    assert np.abs(env.render().astype(int) - nxt[-1]).mean() < 0.05  # the final state's own frame
    env.close()

    replayed = tmp_path / "no_final_state.hdf5"
    with h5py.File(random_lift_file, "r") as fin, h5py.File(replayed, "w") as f:
        for k in fin:
            fin.copy(fin[k], f, name=k)
        for name in ("demo_0", "demo_1"):
            del f[f"data/{name}"].attrs["final_state"]
    out = tmp_path / "next.hdf5"
    assert render_images.main(["--dataset", str(replayed), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    with h5py.File(out, "r") as f:
        again = f["data/demo_0/next_obs/frontview_image"][()]
        assert np.array_equal(again[:-1], nxt[:-1])  # one worker or two, same frames
        assert not np.array_equal(again[-1], obs[-1])  # the replayed last action moved the arm too


def test_resume_after_kill_gives_the_same_file(random_lift_file, rendered_lift_file, tmp_path):
    out = tmp_path / "resumed.hdf5"
    parts = tmp_path / "resumed.hdf5.parts"
    proc = subprocess.Popen([sys.executable, SCRIPT, "--dataset", str(random_lift_file), "--out", str(out),
                             "--workers", "1", "--quiet"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while not list(parts.glob("demo_*.h5")) and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not out.exists(), "a killed run must not leave a finished-looking output"
    done = sorted(p.name for p in parts.glob("demo_*.h5"))
    assert len(done) == 1, f"expected the kill to land after the first demo, found {done}"
    result = subprocess.run([sys.executable, SCRIPT, "--dataset", str(random_lift_file), "--out", str(out), "--workers", "1",
                             "--quiet"], capture_output=True, text=True, check=True)
    assert "(1 this run)" in result.stdout
    assert not parts.exists()
    assert_same(contents(out), contents(rendered_lift_file))


def test_refuses_to_overwrite_input(random_lift_file, capsys):
    from iris_vision.scripts import render_images

    assert render_images.main(["--dataset", str(random_lift_file), "--out", str(random_lift_file), "--quiet"]) == 2
    assert "never modified in place" in capsys.readouterr().err


def test_bad_input_is_a_clear_error(tmp_path, capsys):
    from iris_vision.scripts import render_images

    bad = tmp_path / "bad.hdf5"
    with h5py.File(bad, "w") as f:
        f.create_group("data").attrs["env_args"] = '{"env_name": "Lift"}'
        f["data"].create_group("demo_0").create_dataset("actions", data=np.zeros((3, 7)))
    assert render_images.main(["--dataset", str(bad), "--out", str(tmp_path / "o.hdf5"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "demo_0" in err and "'states'" in err and "fix:" in err


def test_corrupt_read_back_is_rerendered_and_counted(lift_env_args):
    """Simulate the driver's empty-buffer read-back once; the frame returned is the clean one."""
    from iris_vision.envs.robosuite_env import RobosuiteEnv

    env = RobosuiteEnv(lift_env_args)
    renderer = SceneRenderer(env.model_xml(), RenderSpec())
    renderer.sync(env.env.sim.model._model, env.env.sim.data._data)
    clean = renderer.render()
    real_draw, calls = renderer._draw, []

    def flaky_draw():
        calls.append(1)
        frame = real_draw()
        return np.random.default_rng(0).integers(0, 256, frame.shape, dtype=np.uint8) if len(calls) == 1 else frame

    renderer._draw = flaky_draw
    assert np.array_equal(renderer.render(), clean)
    assert renderer.rerenders == 1
    renderer._draw = lambda: np.random.default_rng(1).integers(0, 256, clean.shape, dtype=np.uint8)
    with pytest.raises(CorruptFrameError):
        renderer.render()
    renderer.close()
    env.close()


def test_landmark_ckpt_picks_its_camera_and_size(random_lift_file, tmp_path, capsys):
    """A 64 px frontview_framed encoder: --landmark-ckpt renders 64 px frontview_framed frames, and refuses another --size."""
    from iris_vision.scripts import pretrain_landmarks, render_images

    frames = tmp_path / "framed64.hdf5"
    assert render_images.main(["--dataset", str(random_lift_file), "--out", str(frames), "--camera", "frontview_framed",
                               "--size", "64", "--workers", "1", "--quiet"]) == 0
    tiny = ["data.image_size=64", "data.batch_size=4", "data.valid_frames=4", "model.width=8", "trainer.max_steps=2",
            "trainer.val_every_steps=2", "trainer.checkpoint_every_steps=2", "trainer.accelerator=cpu"]
    assert pretrain_landmarks.main(["--dataset", str(frames), "--out", str(tmp_path / "lm"), "--quiet",
                                    *[f for item in tiny for f in ("--set", item)]]) == 0
    ckpt = str(tmp_path / "lm" / "landmarks.ckpt")
    from landmark import LandmarkEncoder

    with h5py.File(frames, "r") as f:  # the checkpoint keeps how its training frames were made
        assert LandmarkEncoder.load(ckpt).frames_made == json.loads(f["data"].attrs["render_spec"])
    assert LandmarkEncoder.load(ckpt).frames_made["mesh_detail"] == "scaled"
    assert LandmarkEncoder.load(ckpt).frames_made["reflection"] == "cached"
    out = tmp_path / "again.hdf5"
    assert render_images.main(["--dataset", str(random_lift_file), "--out", str(out), "--landmark-ckpt", ckpt,
                               "--workers", "1", "--quiet"]) == 0
    with h5py.File(out, "r") as f, h5py.File(frames, "r") as g:
        assert f["data/demo_0/obs/frontview_framed_image"].shape[1:] == (64, 64, 3)
        assert np.array_equal(f["data/demo_0/obs/frontview_framed_image"][()], g["data/demo_0/obs/frontview_framed_image"][()])
    assert render_images.main(["--dataset", str(random_lift_file), "--out", str(tmp_path / "x.hdf5"), "--landmark-ckpt", ckpt,
                               "--size", "128", "--quiet"]) == 2
    assert "but --size 128 was asked; fix: drop --size" in capsys.readouterr().err
    assert not (tmp_path / "x.hdf5").exists()
    assert render_images.main(["--dataset", str(random_lift_file), "--out", str(tmp_path / "x.hdf5"), "--landmark-ckpt", ckpt,
                               "--mesh-detail", "uniform", "--quiet"]) == 2  # its frames were made with scaled meshes
    assert "frames of scaled mesh detail" in capsys.readouterr().err
    assert render_images.main(["--dataset", str(random_lift_file), "--out", str(tmp_path / "x.hdf5"), "--landmark-ckpt", ckpt,
                               "--reflection", "drawn", "--quiet"]) == 2  # and its reflection cached
    assert "with the reflection cached, but --reflection drawn was asked" in capsys.readouterr().err


# --- workers that die, parents that die -----------------------------------------------------------
@pytest.fixture(scope="module")
def uneven_lift_file(tmp_path_factory, lift_env_args):
    """A 150-step and a 12-step random Lift demo: with two workers (longest first), the short one is
    done while the long one is still being rendered."""
    from iris_vision.data.robomimic_hdf5 import write_dataset
    from iris_vision.demos.random_policy import random_demo

    env = RobosuiteEnv(lift_env_args)
    demos = [random_demo(env, steps=n, seed=s) for s, n in ((2, 150), (3, 12))]
    env.close()
    path = tmp_path_factory.mktemp("uneven") / "uneven.hdf5"
    write_dataset(path, demos, lift_env_args, masks={"train": ["demo_0", "demo_1"]})
    return path


def _render_two_workers(src, out, stderr=subprocess.PIPE):
    return subprocess.Popen([sys.executable, SCRIPT, "--dataset", str(src), "--out", str(out), "--size", "64", "--workers", "2",
                             "--quiet"], stdout=subprocess.PIPE, stderr=stderr, text=True)


def test_a_worker_killed_mid_render_is_replaced_and_the_file_is_the_same(uneven_lift_file, tmp_path):
    """SIGKILL (as the OOM killer or a GL segfault) to the workers while one renders the long demo: the
    run neither hangs nor fails; a new worker renders that demo again, to the same file as one worker."""
    from iris_vision.scripts import render_images

    from conftest import state, wait_for, workers

    out, parts = tmp_path / "out.hdf5", tmp_path / "out.hdf5.parts"
    rendering: list[int] = []

    def busy() -> bool:
        rendering[:] = [p for p in workers(proc.pid) if state(p) == "R"]
        return len(rendering) == 1

    proc = _render_two_workers(uneven_lift_file, out)
    try:
        wait_for(lambda: (parts / "demo_1.h5").exists(), 300, "the short demo", proc)
        time.sleep(0.3)  # its worker goes back to waiting on its pipe (state S); the other renders (state R)
        wait_for(busy, 30, "the busy worker", proc)
        assert not (parts / "demo_0.h5").exists(), "the long demo finished too soon to be killed mid-render"
        os.kill(rendering[0], signal.SIGKILL)
        _, err = proc.communicate(timeout=300)
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    assert "render 'demo_0': its worker died (exit code -9); running it again in a new worker" in err
    ref = tmp_path / "ref.hdf5"
    assert render_images.main(["--dataset", str(uneven_lift_file), "--out", str(ref), "--size", "64", "--workers", "1",
                               "--quiet"]) == 0
    assert_same(contents(out), contents(ref))


def test_workers_orphaned_by_kill_9_of_their_parent_exit_quietly(uneven_lift_file, tmp_path):
    """kill -9 of render_images.py mid-render: its workers end at once, without a traceback."""
    from conftest import alive, children, wait_for, workers

    log = tmp_path / "stderr.txt"
    with open(log, "w") as stderr:
        proc = _render_two_workers(uneven_lift_file, tmp_path / "out.hdf5", stderr=stderr)
    try:
        wait_for(lambda: len(workers(proc.pid)) == 2, 300, "two render workers", proc)
        pids = children(proc.pid)  # the workers, and multiprocessing's resource tracker
        time.sleep(3)  # building their environments and rendering
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        proc.kill()
    wait_for(lambda: not any(alive(p) for p in pids), 10, "the orphaned workers to exit")
    text = log.read_text()
    assert "Traceback" not in text and "BrokenPipe" not in text, text
