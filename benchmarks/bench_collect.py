#!/usr/bin/env python
"""Demonstration collection throughput: env steps/s with one worker and with several.

    python benchmarks/bench_collect.py [--task lift] [--demos 8] [--workers 2]

Each side is a whole collection process (iris-collect, start-up included), same seed, same demos;
no camera is involved (collection never renders).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import h5py


def run(task: str, demos: int, workers: int, out: str) -> tuple[float, int]:
    start = time.time()
    subprocess.run([sys.executable, "-m", "iris_vision.scripts.collect_demos", "--task", task, "--num-demos", str(demos),
                    "--workers", str(workers), "--quiet", "--out", out], check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    with h5py.File(out, "r") as f:
        return time.time() - start, int(f["data"].attrs["total"])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="lift")
    p.add_argument("--demos", type=int, default=8)
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        t1, steps = run(args.task, args.demos, 1, f"{tmp}/one.hdf5")
        tw, steps_w = run(args.task, args.demos, args.workers, f"{tmp}/many.hdf5")
    assert steps == steps_w, "the same seed must give the same demos whatever the workers"
    print(f"{args.task}: {args.demos} demos, {steps} env steps, whole processes:")
    print(f"  1 worker  : {steps / t1:8.0f} steps/s  ({t1:.1f} s)")
    print(f"  {args.workers} workers : {steps / tw:8.0f} steps/s  ({tw:.1f} s)")
    print(f"  ratio     : {t1 / tw:8.2f}x")


if __name__ == "__main__":
    main()
