"""IRIS training and landmark pretraining under Lightning's DDP, 2 CPU processes (gloo), through the
scripts as a user runs them (Lightning's launcher starts rank 1 by running the same command again):
the step count is that of optimizer steps, the loss falls, and rank 0 alone writes the run directory."""

import csv
import os
import subprocess
import sys

import torch

from conftest import ROOT
from iris_helpers import write_lines

DDP = ["--set", "train.strategy=ddp", "--set", "train.devices=2"]
TINY_IRIS = [f"--set={s}" for s in ("train.batch_size=16", "train.log_every=5", "train.ckpt_every=15", "train.precision=32-true",
                                    "algo.actor.lstm_hidden=32", "algo.actor.lstm_layers=1", "algo.actor.mlp=[]",
                                    "algo.actor.lr=0.003", "algo.goal.hidden=[32]", "algo.goal.latent_dim=2",
                                    "algo.action_vae.hidden=[32]", "algo.critic.hidden=[32]", "algo.horizon=4",
                                    "algo.goal.num_samples=4", "algo.critic.value_action_samples=4")]


def run_script(script: str, *args: str, timeout: int = 600) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])),
           "OMP_NUM_THREADS": "1"}
    result = subprocess.run([sys.executable, str(ROOT / "scripts" / script), *args], env=env, capture_output=True, text=True,
                            timeout=timeout)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-5000:]
    return result


def logged(path, key):
    with open(path) as f:
        return [float(r[key]) for r in csv.DictReader(f) if r.get(key)]


def only_rank_zero_wrote(out, checkpoints: set[str]) -> None:
    """Each checkpoint once (a second writer would have raced it or made step_<k>-v1.ckpt), one log version."""
    assert {p.name for p in (out / "checkpoints").iterdir()} == checkpoints
    assert [p.name for p in (out / "logs").iterdir()] == ["version_0"]
    assert not list(out.rglob("*.partial")) and not list(out.rglob("*.tmp"))


def test_iris_trains_with_ddp_on_two_cpu_processes(tmp_path):
    data = write_lines(tmp_path / "lines.hdf5", lengths=(30, 25, 3))
    out = tmp_path / "run"
    run_script("train_iris.py", "--dataset", str(data), "--algo", "iris", "--out", str(out), "--max-steps", "30", "--quiet",
               *TINY_IRIS, *DDP)
    ckpt = torch.load(out / "policy.ckpt", map_location="cpu", weights_only=True)
    assert ckpt["world_size"] == 2  # two processes trained it
    assert ckpt["global_step"] == 30  # optimizer steps, as in one process (not 30 per rank, not 60)
    last = torch.load(out / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=True)  # policy.ckpt: weights only
    adam = last["optimizer_states"][0]["state"]
    assert {int(s["step"]) for s in adam.values()} == {30}
    only_rank_zero_wrote(out, {"step_15.ckpt", "step_30.ckpt", "last.ckpt"})
    actor = logged(out / "logs" / "version_0" / "metrics.csv", "actor_loss")
    assert len(actor) == 6 and actor[-1] < 0.7 * actor[0], actor


def test_landmark_pretraining_runs_with_ddp_on_two_cpu_processes(rendered_lift_file, tmp_path):
    out = tmp_path / "landmarks"
    tiny = ["data.batch_size=4", "data.valid_frames=8", "model.width=16", "trainer.val_every_steps=4",
            "trainer.checkpoint_every_steps=4", "trainer.accelerator=cpu", "trainer.strategy=ddp", "trainer.devices=2",
            "trainer.precision=32-true", "optim.lr=0.003"]
    result = run_script("pretrain_landmarks.py", "--dataset", str(rendered_lift_file), "--out", str(out), "--max-steps", "8",
                        "--quiet", "--set", *tiny)
    assert "GLOBAL_RANK: 1, MEMBER: 2/2" in result.stdout + result.stderr  # Lightning's line as rank 1 joins
    assert torch.load(out / "landmarks.ckpt", map_location="cpu", weights_only=True)["global_step"] == 8
    last = torch.load(out / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=True)  # the resume point
    assert {int(s["step"]) for s in last["optimizer_states"][0]["state"].values()} == {8}
    only_rank_zero_wrote(out, {"step_000004.ckpt", "step_000008.ckpt", "last.ckpt"})
    loss = logged(out / "logs" / "version_0" / "metrics.csv", "train/loss")
    assert loss and (out / "landmarks.png").exists()
    valid = logged(out / "logs" / "version_0" / "metrics.csv", "valid/reconstruction")
    assert len(valid) == 2 and valid[-1] < valid[0], valid  # held-out reconstruction improves


def test_ranks_draw_their_own_batches_and_rank_zero_keeps_the_one_process_stream(tmp_path):
    from types import SimpleNamespace

    from iris_vision.data.sequence import DataConfig, SequenceDataModule
    from iris_vision.training.run import RankSeededBatches

    data = write_lines(tmp_path / "lines.hdf5", lengths=(30, 25, 3))

    def first_batch(rank: int) -> torch.Tensor:
        dm = SequenceDataModule(DataConfig(path=str(data), seq_length=4, batch_size=8, seed=3))
        RankSeededBatches().setup(SimpleNamespace(global_rank=rank, datamodule=dm), None, "fit")
        return next(iter(dm.train_dataloader()))["obs"]

    alone = SequenceDataModule(DataConfig(path=str(data), seq_length=4, batch_size=8, seed=3))
    assert torch.equal(first_batch(0), next(iter(alone.train_dataloader()))["obs"])
    assert not torch.equal(first_batch(0), first_batch(1))
