#!/usr/bin/env python
"""Write a PNG of a rendered dataset's frames: one row per demo, frames evenly spaced in time.

    python scripts/contact_sheet.py --dataset frames.hdf5 --out frames.png [--camera NAME]
"""

from __future__ import annotations

import argparse
import sys

from iris_vision.cli import below_minimum, fail


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--dataset", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--camera", default=None, help="default: the dataset's one camera")
    p.add_argument("--demos", type=int, default=4)
    p.add_argument("--per-demo", type=int, default=6)
    args = p.parse_args(argv)

    bad = below_minimum(args, demos=1, per_demo=1)
    if bad:
        return fail(bad)

    from iris_common.files import atomic_output, check_new_output, output_lock
    from iris_vision.data.robomimic_hdf5 import DatasetError, open_dataset
    from iris_vision.viz.contact_sheet import contact_sheet, write_png
    from landmark.frames import only_camera

    try:
        key = f"{args.camera or only_camera(args.dataset)}_image"
        # As every output: never over an existing file, a directory or the input; complete or absent.
        check_new_output(args.out, inputs=[args.dataset])
        with output_lock(args.out):
            open_dataset(args.dataset, image_keys=[key]).close()
            sheet = contact_sheet(args.dataset, key, args.demos, args.per_demo)  # a damaged frame: DatasetError naming it
            with atomic_output(args.out) as tmp:
                write_png(sheet, tmp)
    except DatasetError as e:
        return fail(e)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
