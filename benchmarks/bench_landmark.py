#!/usr/bin/env python
"""Landmark training speed: images/s of training steps, the model as configured against plain fp32 eager.

    python benchmarks/bench_landmark.py --dataset data/lift_images.hdf5 [--config configs/landmark/lift.yaml]
        [--steps 20] [--variants baseline,channels_last,compile,bf16]

Every variant runs the same training step (jitter, TPS warp, pose/appearance/decoder forward,
losses, backward, Adam) on the same real batches, in this one process, after warm-up steps
(compilation included in warm-up). Ratios are against `baseline`: fp32, NCHW, eager, with the
thin-plate spline evaluated at every pixel (kornia's warp_image_tps).
"""

from __future__ import annotations

import argparse
import contextlib
import time

import torch

# baseline: what a plain implementation does: fp32, NCHW, eager, the spline evaluated at every pixel.
VARIANTS = {
    "baseline": dict(channels_last=False, compile=False, bf16=False, tps_lattice=None),
    "tps_lattice": dict(channels_last=False, compile=False, bf16=False, tps_lattice=32),
    "channels_last": dict(channels_last=True, compile=False, bf16=False, tps_lattice=32),
    "compile": dict(channels_last=True, compile=True, bf16=False, tps_lattice=32),
    "bf16": dict(channels_last=True, compile=False, bf16=True, tps_lattice=32),
}


def images_per_second(cfg: dict, dm, variant: dict, steps: int, warmup: int) -> float:
    from landmark.train import build

    cfg = {**cfg, "trainer": {**cfg["trainer"], "channels_last": variant["channels_last"], "compile": variant["compile"]},
           "augment": {**cfg["augment"], "tps_lattice": variant["tps_lattice"]}}
    torch.manual_seed(0)
    module, _ = build(cfg, dm.hparams.dataset, progress=False)
    module.background.copy_(dm.background())
    opt = module.configure_optimizers()
    batches = iter(dm.train_dataloader())
    autocast = torch.autocast("cpu", dtype=torch.bfloat16) if variant["bf16"] else contextlib.nullcontext()

    def step() -> None:
        opt.zero_grad(set_to_none=True)
        with autocast:
            loss = module.losses(*next(batches), augment=True)["loss"]
        loss.backward()
        opt.step()

    for _ in range(warmup):
        step()
    start = time.perf_counter()
    for _ in range(steps):
        step()
    return steps * cfg["data"]["batch_size"] / (time.perf_counter() - start)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--dataset", required=True)
    p.add_argument("--config", default="configs/landmark/lift.yaml", help="read where it stands, else among the shipped configs")
    p.add_argument("--steps", type=int, default=20)
    p.add_argument("--warmup", type=int, default=3)
    p.add_argument("--variants", default=",".join(VARIANTS))
    args = p.parse_args()

    from iris_common.config import load_yaml
    from iris_common.precision import resolve_precision
    from iris_vision.config_files import find_config

    cfg = load_yaml(find_config(args.config))
    shipped = cfg["trainer"]
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, batch {cfg['data']['batch_size']}, "
          f"{args.steps} timed steps; shipped: channels_last={shipped['channels_last']} compile={shipped['compile']} "
          f"precision={shipped['precision']} ({resolve_precision(shipped['precision'], 'cpu', 'trainer.precision')} here)")
    from landmark.train import build

    _, dm = build(cfg, args.dataset, progress=False)
    dm.setup()  # frames decoded once, shared by every variant
    results = {}
    for name in args.variants.split(","):
        results[name] = images_per_second(cfg, dm, VARIANTS[name], args.steps, args.warmup + 2 * VARIANTS[name]["compile"])
        ratio = results[name] / results["baseline"] if "baseline" in results else float("nan")
        print(f"{name:>14}: {results[name]:6.1f} images/s  ({ratio:.2f}x baseline)", flush=True)


if __name__ == "__main__":
    main()
