#!/usr/bin/env python
"""Linear probe of landmark codes: how well they give the end-effector, object and gripper state.

    python scripts/probe_landmarks.py --ckpt runs/landmarks/X/landmarks.ckpt --dataset F.hdf5 [--out probe.md]

Ridge regression from the codes to robot0_eef_pos, the object position (cube_pos / Can_pos) and the
gripper opening, fitted on the training demos (mask/train) and scored on held-out demos
(mask/valid; every tenth demo when the file lacks them): R² and mean error in cm, beside PCA-32 of
pixels and the untrained architecture on the same split; plus landmark jitter between consecutive
frames relative to their motion, and following: how far the landmark of the resting object is from it
once the object is carried (px).
A file that encode_landmarks.py wrote with this very checkpoint is probed on its stored codes
(obs/landmarks) instead of running the encoder over every frame again.
Writes the table to --out (default: probe.md beside the checkpoint), which must not exist yet, and
with --picture PNG the following landmark's heatmaps on resting and carried held-out frames.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from iris_vision.cli import fail
from iris_vision.interrupts import exits_on_signals


@exits_on_signals("nothing was written under OUT; rerun the same command")
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--ckpt", required=True)
    p.add_argument("--dataset", required=True)
    p.add_argument("--train-key", default=None,
                   help="filter key the probe is fitted on (default: mask/train if the file has mask/train and "
                        "mask/valid, else every tenth demo is held out); a key named must exist")
    p.add_argument("--valid-key", default=None, help="filter key the probe is scored on (default: mask/valid, as above)")
    p.add_argument("--out", default=None)
    p.add_argument("--picture", default=None,
                   help="PNG to write: held-out frames at rest and carried, each with the landmarks and, under it, "
                        "the heatmap of the landmark nearest the resting object (a fixed camera only)")
    p.add_argument("--quiet", action="store_true")
    args = p.parse_args(argv)

    from iris_common.files import atomic_output, check_new_output, output_lock
    from iris_vision.data.robomimic_hdf5 import open_dataset, read_masks
    from iris_vision.eval.landmark_probe import format_probe, probe
    from landmark import LandmarkEncoder
    from landmark.frames import split_keys
    from landmark.pictures import save_png

    out = Path(args.out or Path(args.ckpt).with_name("probe.md"))
    try:
        # As every output: checked before the work (not an existing file, a directory or an input), one
        # run at a time (OUT.lock), written complete or not at all.
        check_new_output(out, inputs=[args.ckpt, args.dataset])
        if args.picture:
            check_new_output(args.picture, inputs=[args.ckpt, args.dataset])
        with output_lock(out):
            with open_dataset(args.dataset) as f:  # the file's checks (NaN in the probe's targets, say), and its masks
                masks = read_masks(f)
            # split_demos' rule, here before the encoder loads: a filter key named and absent is refused
            keys = split_keys(args.dataset, masks, args.train_key, args.valid_key)
            split = (f"train: mask/{keys[0]}, scored: mask/{keys[1]}" if keys
                     else "every tenth demo held out: the file has no mask/train and mask/valid")
            encoder = LandmarkEncoder.load(args.ckpt)
            result = probe(encoder, args.dataset, args.train_key, args.valid_key, progress=not args.quiet)
            table = f"Probe of {args.ckpt} on {args.dataset} ({split})\n\n" + format_probe(result)
            if args.picture:
                if result.picture is None:
                    raise ValueError(f"{args.ckpt}: camera '{encoder.camera}' moves with the arm, so no landmark "
                                     "follows a fixed object and there is no picture; fix: drop --picture")
                save_png(args.picture, result.picture)
            with atomic_output(out) as tmp:
                tmp.write_text(table + "\n")
    except (OSError, ValueError) as e:
        return fail(e)
    print(table)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
