#!/usr/bin/env python
"""Encode a dataset's frames into 32-D landmark codes.

    python scripts/encode_landmarks.py --ckpt runs/landmarks/X/landmarks.ckpt --dataset F.hdf5 --out G.hdf5

G is F plus obs/landmarks (N, 32) float32 (and next_obs/landmarks where F has next_obs), with the
checkpoint's path and sha256 in data.attrs['landmark_ckpt'] / ['landmark_ckpt_sha256']. F is
never modified; G appears only when complete.
"""

from __future__ import annotations

import argparse
import sys

from iris_vision.cli import fail
from iris_vision.interrupts import exits_on_signals


@exits_on_signals("nothing was written under OUT; rerun the same command")
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--ckpt", required=True)
    p.add_argument("--dataset", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--device", default="cuda" if _cuda() else "cpu")
    p.add_argument("--quiet", action="store_true")
    args = p.parse_args(argv)

    from iris_vision.datasets.encode_landmarks import encode_dataset
    from landmark import LandmarkEncoder

    try:
        encoder = LandmarkEncoder.load(args.ckpt, args.device)
        frames = encode_dataset(encoder, args.dataset, args.out, progress=not args.quiet)
    except (OSError, ValueError) as e:
        return fail(e)
    print(f"wrote {args.out}: obs/landmarks for {frames} frames ({encoder.code_dim}-D) from {args.ckpt}")
    return 0


def _cuda() -> bool:
    import torch

    return torch.cuda.is_available()


if __name__ == "__main__":
    sys.exit(main())
