"""scripts/train_iris.py end to end: run directory, resume, clear errors, image observations and the
evaluator hook (closed-loop rollouts are tests/test_eval.py's)."""

import hashlib
import json

import numpy as np
import pytest
import torch
import yaml

from iris_vision.algos import load_policy
from iris_vision.scripts import train_iris
from iris_vision.training.run import train

from iris_helpers import tiny_config, write_lines

SMALL = ["--set", "train.batch_size=16", "--set", "train.log_every=5", "--set", "train.precision=32-true",
         "--set", "train.ckpt_every=5",
         "--set", "algo.actor.lstm_hidden=16", "--set", "algo.actor.lstm_layers=1", "--set", "algo.goal.hidden=[16]",
         "--set", "algo.actor.mlp=[]", "--set", "algo.horizon=4", "--quiet"]


@pytest.fixture(scope="module")
def lines(tmp_path_factory):
    return write_lines(tmp_path_factory.mktemp("d") / "lines.hdf5", lengths=(30, 25, 3))


def step_of(path):
    return torch.load(path, map_location="cpu", weights_only=True)["global_step"]


def test_run_directory_and_resume(lines, tmp_path):
    out = tmp_path / "run"
    argv = ["--dataset", str(lines), "--algo", "iris_no_goal_vae", "--out", str(out), "--max-steps", "10", "--seed", "3"] + SMALL
    assert train_iris.main(argv) == 0
    cfg = yaml.safe_load((out / "config.yaml").read_text())
    assert cfg["train"]["batch_size"] == 16 and cfg["algo"]["horizon"] == 4 and cfg["train"]["seed"] == 3
    assert step_of(out / "policy.ckpt") == 10 and (out / "checkpoints" / "step_5.ckpt").exists()
    assert (out / "logs" / "version_0" / "metrics.csv").exists()
    assert train_iris.main(argv) == 2  # the directory holds a run: refuse to overwrite it
    assert train_iris.main(["--dataset", str(lines), "--out", str(out), "--resume", "--max-steps", "20", "--quiet"]) == 0
    assert step_of(out / "policy.ckpt") == 20
    assert (out / "logs" / "version_1" / "metrics.csv").exists()  # the first run's log is kept
    assert not list(out.rglob("*.partial"))
    moved = out.rename(tmp_path / "moved")  # Lightning no longer knows last.ckpt as its own: it must still write it
    assert train_iris.main(["--dataset", str(lines), "--out", str(moved), "--resume", "--max-steps", "25", "--quiet"]) == 0
    assert step_of(moved / "checkpoints" / "last.ckpt") == 25 and not list(moved.glob("checkpoints/last-*"))


def test_resume_with_other_observation_widths_is_a_clear_error(lines, tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["--dataset", str(lines), "--algo", "iris_no_goal_vae", "--out", str(out), "--max-steps", "5"]
    assert train_iris.main(argv + SMALL) == 0
    wider = write_lines(tmp_path / "wide.hdf5", lengths=(20,), width=3)
    assert train_iris.main(["--dataset", str(wider), "--out", str(out), "--resume", "--max-steps", "10", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "'obs/agent_pos'" in err and "checkpoint has 2, data has 3" in err and "fix:" in err


def test_unknown_override_is_refused(lines, tmp_path, capsys):
    assert train_iris.main(["--dataset", str(lines), "--out", str(tmp_path / "r"), "--set", "train.batch_sise=3"]) == 2
    assert "train.batch_sise" in capsys.readouterr().err


def test_image_observations_from_stored_landmarks(tmp_path):
    ckpt = tmp_path / "landmark.ckpt"
    ckpt.write_bytes(b"encoder weights")
    sha = hashlib.sha256(ckpt.read_bytes()).hexdigest()
    rng = np.random.default_rng(0)
    path = write_lines(tmp_path / "lm.hdf5", lengths=(20, 15),
                       extra_obs={"landmarks": lambda n: rng.uniform(-1, 1, (n, 32)).astype(np.float32)},
                       attrs={"landmark_ckpt": str(ckpt), "landmark_ckpt_sha256": sha, "landmark_camera": "frontview",
                              "render_spec": json.dumps({"camera": "frontview", "size": 128, "fast": True})})
    model = train(tiny_config("iris", max_steps=5), path, tmp_path / "run", obs_mode="image", progress=False)
    assert model.spec.mode == "image" and model.spec.keys == ["landmarks"] and model.spec.dim == 32
    policy = load_policy(tmp_path / "run" / "policy.ckpt")
    assert policy.spec.landmark_sha256 == sha and policy.spec.camera == "frontview" and policy.spec.image_size == 128
    assert policy.spec.render_spec["fast"] is True
    assert policy.encoder_blob["sha256"] == sha and policy.encoder_blob["bytes"] == b"encoder weights"  # self-contained
    assert policy.select_action({"landmarks": np.zeros((3, 32))}).shape == (3, 2)


def test_eval_callback_keeps_the_best_checkpoint(lines, tmp_path):
    scores = iter([10.0, 70.0, 30.0])
    seen = []

    def evaluate(path):
        seen.append(path)
        return {"success_rate": next(scores)}

    cfg = tiny_config("bc", max_steps=15, eval_every=5)
    train(cfg, lines, tmp_path / "run", evaluate=evaluate, progress=False)
    assert [p.rsplit("/", 1)[1] for p in seen] == ["step_5.ckpt", "step_10.ckpt", "step_15.ckpt"]
    assert step_of(tmp_path / "run" / "eval" / "best.ckpt") == 10


def _landmark_file(path, proprio: bool):
    """write_lines with stored 32-D landmarks (and, with `proprio`, the robot's eef pose and gripper)."""
    rng = np.random.default_rng(0)
    extra = {"landmarks": lambda n: rng.uniform(-1, 1, (n, 32)).astype(np.float32)}
    if proprio:
        extra.update({"robot0_eef_pos": lambda n: rng.normal(0, 0.05, (n, 3)),
                      "robot0_eef_quat": lambda n: rng.normal(0, 0.1, (n, 4)),
                      "robot0_gripper_qpos": lambda n: rng.uniform(-0.04, 0.04, (n, 2))})
    return write_lines(path, lengths=(20, 15), extra_obs=extra)


def test_observation_mode_sets_the_policy_input_width(tmp_path, capsys):
    path = _landmark_file(tmp_path / "lm.hdf5", proprio=True)
    widths = {}
    for mode in ("image", "image_proprio"):
        assert train_iris.main(["--obs", mode, "--dataset", str(path), "--algo", "iris", "--out", str(tmp_path / mode),
                                "--max-steps", "2"] + SMALL) == 0
        policy = load_policy(tmp_path / mode / "policy.ckpt")
        assert policy.spec.mode == mode  # recorded in the checkpoint
        # IRIS's low level reads [s, goal] and its goal cVAE proposes goals in the same space as s
        widths[mode] = (policy.spec.dim, policy.actor.lstm.input_size, policy.obs_mean.shape[0])
        obs = {"landmarks": np.zeros((2, 32)), "robot0_eef_pos": np.zeros((2, 3)), "robot0_eef_quat": np.zeros((2, 4)),
               "robot0_gripper_qpos": np.zeros((2, 2))}
        assert policy.select_action(obs).shape == (2, 2) and policy.current_goal().shape == (2, policy.spec.dim)
    assert widths == {"image": (32, 64, 32), "image_proprio": (41, 82, 41)}
    # resuming the image run on image_proprio observations is refused, naming both modes
    assert train_iris.main(["--obs", "image_proprio", "--dataset", str(path), "--out", str(tmp_path / "image"), "--resume",
                            "--max-steps", "4", "--quiet"]) == 2
    assert "checkpoint was trained with --obs image, this run asks for --obs image_proprio" in capsys.readouterr().err
    # an image_proprio run on a file without the robot's proprioception says what is missing and what to do
    bare = _landmark_file(tmp_path / "bare.hdf5", proprio=False)
    assert train_iris.main(["--obs", "image_proprio", "--dataset", str(bare), "--out", str(tmp_path / "bare"), "--max-steps", "2",
                            "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "'obs/robot0_eef_pos'" in err and "fix: --obs image_proprio needs" in err


def _train_in_background(lines, out, *extra):
    """train_iris.py in its own process, with no checkpoint for the first 10^6 steps."""
    import subprocess
    import sys

    from conftest import ROOT

    sets = ["train.ckpt_every=1000000", "algo.actor.hidden=[16]", "train.batch_size=16", "train.precision=32-true"]
    return subprocess.Popen([sys.executable, str(ROOT / "scripts" / "train_iris.py"), "--dataset", str(lines), "--algo", "bc",
                             "--out", str(out), "--max-steps", "1000000", *[a for s in sets for a in ("--set", s)], *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_a_start_killed_before_its_first_checkpoint_can_be_rerun(lines, tmp_path):
    """kill -9 before the first checkpoint leaves config.yaml and no checkpoint: rerunning the command
    starts the run again, and so does --resume (no "pass --resume" / "start without --resume" loop)."""
    import shutil
    import signal

    from conftest import wait_for

    out = tmp_path / "run"
    proc = _train_in_background(lines, out, "--quiet")
    try:
        wait_for(lambda: (out / "logs").exists(), 300, "training to start", proc)  # config.yaml is written just before
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        proc.kill()
    assert (out / "config.yaml").exists() and not list(out.rglob("*.ckpt"))
    shutil.copytree(out, tmp_path / "again")
    argv = ["--dataset", str(lines), "--algo", "bc", "--max-steps", "5", "--set", "algo.actor.hidden=[16]", "--set",
            "train.batch_size=16", "--set", "train.precision=32-true", "--quiet"]
    assert train_iris.main(argv + ["--out", str(out)]) == 0
    assert step_of(out / "policy.ckpt") == 5
    again = ["--dataset", str(lines), "--out", str(tmp_path / "again"), "--resume", "--max-steps", "5", "--quiet"]
    assert train_iris.main(again) == 0
    assert step_of(tmp_path / "again" / "policy.ckpt") == 5


def test_sigint_saves_the_step_it_stopped_at_and_resume_continues(lines, tmp_path):
    """SIGINT (Ctrl-C) mid-training: exit 130 (interrupted), last.ckpt holds the step reached, --resume goes on from it."""
    import signal

    from conftest import wait_for

    out = tmp_path / "run"
    proc = _train_in_background(lines, out, "--quiet")
    try:
        wait_for(lambda: list((out / "logs").glob("version_0/metrics.csv")), 300, "some steps", proc)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert "interrupted by SIGINT" in err and "Traceback" not in err
    reached = step_of(out / "checkpoints" / "last.ckpt")
    assert 0 < reached < 1_000_000 and not (out / "policy.ckpt").exists()
    resume = ["--dataset", str(lines), "--out", str(out), "--resume", "--max-steps", str(reached + 5), "--quiet"]
    assert train_iris.main(resume) == 0
    assert step_of(out / "policy.ckpt") == reached + 5


def test_progress_off_a_terminal_is_a_few_lines(lines, tmp_path, capsys):
    """Under pytest stderr is not a terminal, as in `run.sh > log`: tqdm bars redraw at most every 30 s
    and Lightning's bar becomes one plain line per 30 s (here: the final one), not a redraw per step."""
    import io

    from landmark.progress import on_terminal, progress_bar

    assert not on_terminal()
    log = io.StringIO()
    for _ in progress_bar(range(5000), file=log, desc="loop"):
        pass
    assert log.getvalue().count("\r") <= 3  # the first draw and the final one (tqdm's default: every 0.1 s)
    train(tiny_config("bc", max_steps=10, log_every=1), lines, tmp_path / "run", progress=True)
    err = capsys.readouterr().err
    assert "train step 10/10" in err and "\r" not in err


def test_progress_line_rate_is_since_the_line_before(monkeypatch, capsys):
    """A pause (SIGSTOP, another job) slows the next line's rate and time left, not every later one;
    the final line gives the whole run's rate."""
    import types

    from landmark import progress

    clock = [0.0]
    monkeypatch.setattr(progress.time, "monotonic", lambda: clock[0])
    bar = progress._line_progress()(interval_s=10.0)
    bar.get_metrics = lambda trainer, pl_module: {}
    trainer = types.SimpleNamespace(global_step=0, max_steps=1000)
    bar.on_train_start(trainer, None)
    for step, t in [(100, 10.0), (150, 15.0), (200, 60.0), (300, 70.0)]:  # the line at 150 is due at 20 s
        trainer.global_step, clock[0] = step, t
        bar.on_train_batch_end(trainer, None, None, None, 0)
    bar.on_train_end(trainer, None)
    lines = capsys.readouterr().err.splitlines()
    assert lines == ["train step 100/1000 (10.0 steps/s, 1.5 min left)",
                     "train step 200/1000 (2.0 steps/s, 6.7 min left)",
                     "train step 300/1000 (10.0 steps/s, 1.2 min left)",
                     "train step 300/1000 (4.3 steps/s over the run)"]


def test_num_threads_null_is_torch_s_default_shared_out_under_cpu_ddp():
    import torch

    from iris_vision.training.run import intra_op_threads

    cores = torch.get_num_threads()
    one = {"num_threads": None, "devices": 1, "strategy": "auto", "accelerator": "cpu"}
    assert intra_op_threads(one) == cores
    assert intra_op_threads({**one, "num_threads": 3}) == 3
    assert intra_op_threads({**one, "devices": 2, "strategy": "ddp"}) == max(1, cores // 2)
    assert intra_op_threads({**one, "devices": 2, "strategy": "ddp", "accelerator": "gpu"}) == cores


def _learning_rates(path):
    groups = torch.load(path, map_location="cpu", weights_only=True)["optimizer_states"][0]["param_groups"]
    return np.array([g["lr"] for g in groups])


def test_cosine_schedule_ends_every_network_at_zero_and_stretches_on_resume(lines, tmp_path, capsys):
    def run(out, *extra):
        return train_iris.main(["--dataset", str(lines), "--algo", "iris", "--out", str(tmp_path / out), "--max-steps", "10",
                                *SMALL, *extra])

    assert run("constant") == 0  # robomimic's default: every network keeps its configured rate
    initial = _learning_rates(tmp_path / "constant" / "checkpoints" / "last.ckpt")
    assert len(initial) == 4 and _learning_rates(tmp_path / "constant" / "checkpoints" / "step_5.ckpt") == pytest.approx(initial)
    assert run("cosine", "--set", "algo.lr_schedule=cosine") == 0
    assert _learning_rates(tmp_path / "cosine" / "checkpoints" / "step_5.ckpt") == pytest.approx(initial / 2)  # halfway
    assert _learning_rates(tmp_path / "cosine" / "checkpoints" / "last.ckpt") == pytest.approx(0 * initial, abs=1e-12)
    resume = ["--dataset", str(lines), "--out", str(tmp_path / "cosine"), "--resume", "--max-steps", "20", "--quiet"]
    assert train_iris.main(resume) == 0  # the schedule follows the new last step
    three_quarters = initial * 0.5 * (1 + np.cos(np.pi * 0.75))
    assert _learning_rates(tmp_path / "cosine" / "checkpoints" / "step_15.ckpt") == pytest.approx(three_quarters)
    assert _learning_rates(tmp_path / "cosine" / "checkpoints" / "last.ckpt") == pytest.approx(0 * initial, abs=1e-12)
    assert run("bad", "--set", "algo.lr_schedule=linear") == 2
    assert "algo.lr_schedule='linear'" in capsys.readouterr().err
