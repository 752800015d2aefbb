#!/usr/bin/env python
"""Render camera frames for every state of a robomimic-layout dataset.

    python scripts/render_images.py --dataset IN.hdf5 --out OUT.hdf5 [--camera frontview] [--size 128]
        [--landmark-ckpt C] (camera, size, mesh detail and reflection of the frames landmark checkpoint C was trained on)
        [--workers N] [--backend auto|egl|osmesa] [--full-meshes] [--max-error-mm 2.0] [--mesh-detail scaled|uniform]
        [--reflection cached|drawn]

Writes obs/<camera>_image (N, size, size, 3) uint8, upright (and next_obs/... where IN has next_obs),
plus everything else of IN, to OUT. IN is never modified. Rerun the same command to resume. A
worker that dies (OOM, GL crash) is replaced and its demo rendered again; SIGTERM/SIGINT end the
workers and exit 143/130, finished demos kept for the rerun.
"""

from __future__ import annotations

import argparse
import os
import sys

from iris_vision.cli import below_minimum, fail
from iris_vision.interrupts import exits_on_signals


@exits_on_signals("finished demos stay in OUT.parts; rerun the same command to resume")
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--dataset", required=True, help="input robomimic-layout HDF5 with states and model_file")
    p.add_argument("--out", required=True, help="output HDF5 (written as OUT.partial, renamed when complete)")
    p.add_argument("--camera", default=None,
                   help="camera (default frontview; frontview_framed: looks down 30 degrees at the gripper's work area; "
                        "frontview_steep, Can only: 60 degrees, for depth)")
    p.add_argument("--size", type=int, default=None, help="frame side in pixels (default 128)")
    p.add_argument("--landmark-ckpt", default=None,
                   help="render what this landmark checkpoint reads: its camera, size, mesh detail and reflection")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="render processes (default: one per core)")
    p.add_argument("--backend", default="auto", choices=["auto", "egl", "osmesa"])
    p.add_argument("--full-meshes", action="store_true",
                   help="draw the scene as robosuite does: original visual meshes, reflection drawn (slower)")
    p.add_argument("--max-error-mm", type=float, default=2.0,
                   help="how far (95th percentile, mm) a simplified visual mesh may stray from the original")
    p.add_argument("--mesh-detail", default=None, choices=["scaled", "uniform"],
                   help="scaled (default): --max-error-mm per mesh, the Panda's shoulder, wrist and hand 1/4 of it, the "
                        "pedestal 1.5x (>= 35 dB on both front cameras); uniform: the same for every mesh, as frames "
                        "were made before (the shipped encoders' training frames)")
    p.add_argument("--reflection", default=None, choices=["cached", "drawn"],
                   help="cached (default): the floor's reflection of the static scene drawn once and pasted where it "
                        "shows (one pass a frame instead of two); drawn: mirrored every frame, as frames were made "
                        "before (the shipped encoders' training frames)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    args = p.parse_args(argv)

    bad = below_minimum(args, size=1, workers=1)
    if bad:
        return fail(bad)

    from iris_vision.gl_backend import RenderBackendError, select_backend

    try:
        backend = select_backend(args.backend)
    except RenderBackendError as e:
        return fail(e)

    from iris_vision.data.robomimic_hdf5 import DatasetError
    from iris_vision.datasets.render_frames import render_dataset
    from iris_vision.render.renderer import RenderSpec

    camera, size = args.camera or "frontview", args.size or 128
    if args.landmark_ckpt:
        from landmark import LandmarkEncoder

        try:
            encoder = LandmarkEncoder.load(args.landmark_ckpt)
        except (OSError, ValueError) as e:
            return fail(e)
        # A checkpoint that does not say how its frames were made predates both: uniform, drawn (RenderSpec.from_stored)
        made = RenderSpec.from_stored(encoder.frames_made or {})
        reads = {"camera": encoder.camera, "size": int(encoder.image_size), "mesh_detail": made.mesh_detail,
                 "reflection": made.reflection}
        asked = {k: getattr(args, k) for k in reads if getattr(args, k) is not None}
        if any(asked[k] != reads[k] for k in asked):
            flags = {"--" + k.replace("_", "-"): v for k, v in asked.items()}
            return fail(f"--landmark-ckpt {args.landmark_ckpt} reads {encoder.camera} {encoder.image_size}px frames of "
                        f"{made.mesh_detail} mesh detail with the reflection {made.reflection}, but "
                        f"{' '.join(f'{k} {v}' for k, v in flags.items())} was asked; fix: drop {'/'.join(flags)}")
        camera, size, mesh_detail, reflection = reads.values()
    else:
        mesh_detail, reflection = args.mesh_detail or "scaled", args.reflection or "cached"
    spec = RenderSpec(camera=camera, size=size, fast=not args.full_meshes, max_error_mm=args.max_error_mm,
                      mesh_detail=mesh_detail, reflection=reflection)
    from iris_vision.workers import WorkerError

    try:
        report = render_dataset(args.dataset, args.out, spec, workers=args.workers, backend=backend, progress=not args.quiet)
    # WorkerError: a demo keeps killing its worker (finished demos stay); ValueError: e.g. a camera the model lacks
    except (DatasetError, WorkerError, ValueError) as e:
        return fail(e)
    print(
        f"rendered {report.frames} frames of {report.demos} demos ({report.rendered_demos} this run) to {args.out} "
        f"in {report.seconds:.1f} s ({report.fps:.1f} frames/s, backend {backend}, {args.workers} workers); "
        f"corrupt frames re-rendered: {report.rerenders}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
