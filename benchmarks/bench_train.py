#!/usr/bin/env python
"""Gradient steps/s of each algorithm at robomimic's default sizes (configs/iris/<algo>.yaml:
batch 100, T = 10, LSTM 2x400, 1024x1024 MLPs) on 32-D observations and 7-D actions, fp32 against
bf16 autocast, measured in this process, one after the other, through the real Trainer and data
module.

    python benchmarks/bench_train.py [--algos iris,bc,...] [--steps 30] [--warmup 5] [--threads 1]

For scale: robomimic's own IRIS at these sizes trains at about 6 steps/s on this 2-core machine
(a figure quoted from an earlier measurement, not measured here).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROBOMIMIC_IRIS_STEPS_PER_S = 6.0


def synthetic_dataset(path: Path, demos: int = 20, steps: int = 200) -> None:
    import numpy as np

    from iris_vision.data.robomimic_hdf5 import Demo, write_dataset
    from iris_vision.envs.robosuite_tasks import ROBOSUITE_ENV_TYPE

    rng = np.random.default_rng(0)
    out = []
    for _ in range(demos):
        rewards = np.zeros(steps)
        rewards[-1] = 1
        out.append(Demo(actions=rng.uniform(-1, 1, (steps, 7)), rewards=rewards, dones=rewards.astype(np.int64),
                        obs={"landmarks": rng.normal(size=(steps, 32)).astype(np.float32)}))
    env_args = {"env_name": "Lift", "type": ROBOSUITE_ENV_TYPE, "env_kwargs": {}}
    write_dataset(path, out, env_args, masks={"train": [f"demo_{i}" for i in range(demos)]})


def steps_per_second(algo: str, precision: str, dataset: Path, steps: int, warmup: int, threads: int) -> float:
    import lightning as L

    from iris_vision.algos import algo_class
    from iris_vision.algos.config import load_config
    from iris_vision.data.sequence import DataConfig, SequenceDataModule
    from iris_vision.training.run import seq_length

    class Clock(L.Callback):
        def on_train_batch_end(self, trainer, *args):
            if trainer.global_step == warmup:
                self.start = time.perf_counter()

    cfg = load_config(algo)
    dm = SequenceDataModule(DataConfig(path=str(dataset), obs_mode="image", seq_length=seq_length(cfg["algo"]), batch_size=100))
    model = algo_class(algo)(algo=cfg["algo"], spec=dm.spec.to_dict(), action_dim=7, env_args=dm.env_args)
    model.fit_stats(dm)
    clock = Clock()
    trainer = L.Trainer(max_steps=warmup + steps, precision=precision, accelerator="cpu", logger=False,
                        enable_checkpointing=False, enable_progress_bar=False, enable_model_summary=False, callbacks=[clock])
    trainer.fit(model, datamodule=dm)
    return steps / (time.perf_counter() - clock.start)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algos", default="iris,iris_no_q,iris_no_goal_vae,bc,bc_rnn,bcq")
    p.add_argument("--steps", type=int, default=30)
    p.add_argument("--warmup", type=int, default=5)
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args(argv)
    os.environ["OMP_NUM_THREADS"] = str(args.threads)
    import torch

    torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, {args.threads} thread(s), {args.steps} timed steps after {args.warmup} warm-up")
    with tempfile.TemporaryDirectory() as d:
        dataset = Path(d) / "synthetic.hdf5"
        synthetic_dataset(dataset)
        print("| algo | fp32 steps/s | bf16 steps/s | bf16 / fp32 | best / robomimic IRIS (6/s, quoted) |\n|---|---|---|---|---|")
        for algo in args.algos.split(","):
            fp32 = steps_per_second(algo, "32-true", dataset, args.steps, args.warmup, args.threads)
            bf16 = steps_per_second(algo, "bf16-mixed", dataset, args.steps, args.warmup, args.threads)
            vs_robomimic = max(fp32, bf16) / ROBOMIMIC_IRIS_STEPS_PER_S
            print(f"| {algo} | {fp32:.2f} | {bf16:.2f} | {bf16 / fp32:.2f} | {vs_robomimic:.2f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
