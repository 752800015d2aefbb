#!/usr/bin/env python
"""Print a dataset's statistics and write its pictures.

    python scripts/dataset_info.py --dataset F.hdf5 [--out-dir DIR]

Prints demos, transitions, length mean/std/min/max, strategies, injected-suboptimality totals and
filter keys; writes DIR/<name>_lengths.png, and for Graph Reach DIR/<name>_paths.png. Works on any
robomimic-layout file.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from iris_vision.cli import fail


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--dataset", required=True)
    p.add_argument("--out-dir", default=None, help="where the PNGs go (default: beside the dataset)")
    args = p.parse_args(argv)

    from iris_common.files import atomic_output, check_new_output
    from iris_vision.data.info import dataset_info
    from iris_vision.data.robomimic_hdf5 import DatasetError, open_dataset
    from iris_vision.envs.graph_reach import ENV_NAME
    from iris_vision.viz.dataset_plots import graph_reach_paths, length_histogram

    path = Path(args.dataset)
    out_dir = Path(args.out_dir) if args.out_dir else path.parent
    try:
        # The pictures are redrawn from the dataset each time (as make_report's), each complete or absent;
        # --out-dir must be a directory, and a disk that refuses them is one line.
        check_new_output(out_dir, inputs=[path], directory=True)
        with open_dataset(path) as f:
            info = dataset_info(f)
            print("\n".join(info.lines()))
            pictures = [out_dir / f"{path.stem}_lengths.png"]
            with atomic_output(pictures[0]) as tmp:
                length_histogram(info.lengths, f"{path.name}: {len(info.lengths)} demos", tmp)
            if info.env_name == ENV_NAME:
                pictures.append(out_dir / f"{path.stem}_paths.png")
                with atomic_output(pictures[-1]) as tmp:
                    graph_reach_paths(f, tmp)
    except DatasetError as e:
        return fail(e)
    print("wrote " + ", ".join(str(p) for p in pictures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
