#!/usr/bin/env python
"""Dataset rendering speed: robosuite's default per-frame loop against scripts/render_images.py.

    python benchmarks/bench_render.py [--task lift] [--demos 4] [--steps 600] [--workers 2] [--mesh-detail scaled uniform]
        [--reflection cached drawn]

The default size is Lift-like (the paper's Lift demos average 622 steps); start-up, ~3 s per
process, weighs more on smaller runs (--demos 6 --steps 150 shows it).

Both sides run as whole processes on the same states (a random-policy dataset made first), so
start-up and imports count (the one-time mesh simplification is cached beforehand). The baseline
is what robomimic's dataset_states_to_obs does per frame: set the state in a camera-enabled
robosuite env, forward, and compute robosuite's observations, which render the camera
(`--baseline render` calls only sim.render instead: a leaner loop, measured ~6 % faster).
Prints frames/s of each, the ratio, and PSNR / mean abs diff of our frames against the
baseline's (full meshes). Each pair of the --mesh-detail and --reflection values is timed against
the one baseline run, side by side.
"""

from __future__ import annotations

import argparse
import itertools
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

# The programs as an install runs them (iris-collect, iris-render), whatever the working directory.
COLLECT = [sys.executable, "-m", "iris_vision.scripts.collect_demos"]
RENDER = [sys.executable, "-m", "iris_vision.scripts.render_images"]


def baseline_loop(dataset: str, frames_out: str, camera: str, size: int, mode: str) -> None:
    """robosuite's default loop, as robomimic's dataset_states_to_obs runs it: one env with robosuite's
    own off-screen renderer and camera observations; per frame set the state, forward, and read the
    observations (robosuite renders the camera there). Frames are flipped upright, as ours are."""
    from iris_vision.gl_backend import ensure_backend

    ensure_backend()
    import json

    import h5py
    import robosuite

    from iris_vision.data.robomimic_hdf5 import demo_names

    key = f"{camera}_image"
    with h5py.File(dataset, "r") as f:
        env_args = json.loads(f["data"].attrs["env_args"])
        kwargs = dict(env_args["env_kwargs"], has_offscreen_renderer=True, use_camera_obs=True,
                      camera_names=[camera], camera_heights=size, camera_widths=size)
        env = robosuite.make(env_args["env_name"], **kwargs)
        env.reset()
        frames = []
        for name in demo_names(f):
            env.reset_from_xml_string(env.edit_model_xml(f["data"][name].attrs["model_file"]))
            for state in f["data"][name]["states"][()]:
                env.sim.set_state_from_flattened(state)
                env.sim.forward()
                if mode == "observations":
                    frame = env._get_observations(force_update=True)[key]
                else:
                    frame = env.sim.render(width=size, height=size, camera_name=camera)
                frames.append(frame[::-1])
    np.save(frames_out, np.stack(frames))


def timed(cmd: list[str], env: dict | None = None) -> float:
    start = time.time()
    subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.time() - start


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="lift")
    p.add_argument("--demos", type=int, default=4)
    p.add_argument("--steps", type=int, default=600)
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    p.add_argument("--camera", default="frontview")
    p.add_argument("--size", type=int, default=128)
    p.add_argument("--baseline", default="observations", choices=["observations", "render"])
    p.add_argument("--mesh-detail", nargs="+", default=["scaled"], choices=["scaled", "uniform"],
                   help="render_images.py's mesh detail(s) to time (default: scaled, its default)")
    p.add_argument("--reflection", nargs="+", default=["cached"], choices=["cached", "drawn"],
                   help="render_images.py's reflection(s) to time (default: cached, its default)")
    p.add_argument("--baseline-loop", nargs=2, metavar=("DATASET", "FRAMES_NPY"), help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.baseline_loop:
        return baseline_loop(*args.baseline_loop, args.camera, args.size, args.baseline)

    import h5py

    from iris_vision.data.robomimic_hdf5 import demo_names

    py = sys.executable
    quiet = dict(check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    with tempfile.TemporaryDirectory() as tmp:
        src, ref = f"{tmp}/states.hdf5", f"{tmp}/baseline.npy"
        # --policy random: --steps is the random policy's demo length; collect's default (scripted)
        # ignores it and ends each demo at its success, so the frame count would not be demos x steps.
        subprocess.run([*COLLECT, "--task", args.task, "--policy", "random", "--num-demos", str(args.demos),
                        "--steps", str(args.steps), "--out", src], **quiet)
        t_base = timed([py, __file__, "--baseline-loop", src, ref, "--camera", args.camera, "--size", str(args.size),
                        "--baseline", args.baseline])
        base = np.load(ref)
        n = len(base)
        print(f"{args.task}, {n} frames at {args.size}x{args.size} ({args.demos} demos x {args.steps}, {args.camera}), "
              "whole processes:")
        print(f"  robosuite loop ({args.baseline[:3]}) : {n / t_base:6.1f} frames/s  ({t_base:.1f} s)")
        # Simplified meshes are made once per machine and cached: each detail warms its cache on a tiny file first.
        subprocess.run([*COLLECT, "--task", args.task, "--policy", "random", "--num-demos", "1", "--steps", "2",
                        "--out", f"{tmp}/tiny.hdf5"], **quiet)
        for detail, reflection in itertools.product(args.mesh_detail, args.reflection):
            common = ["--quiet", "--camera", args.camera, "--size", str(args.size), "--mesh-detail", detail,
                      "--reflection", reflection]
            variant = f"{detail}, reflection {reflection}"
            subprocess.run([*RENDER, "--dataset", f"{tmp}/tiny.hdf5", "--out", f"{tmp}/warm_{detail}_{reflection}.hdf5",
                            "--workers", "1", *common], **quiet)
            out = f"{tmp}/frames_{detail}_{reflection}.hdf5"
            t_ours = timed([*RENDER, "--dataset", src, "--out", out, "--workers", str(args.workers), *common])
            with h5py.File(out, "r") as f:
                ours = np.concatenate([f["data"][k]["obs"][f"{args.camera}_image"][()] for k in demo_names(f)])
            if len(ours) != n:
                raise RuntimeError(f"render_images.py wrote {len(ours)} frames, the baseline {n}")
            diff = ours.astype(np.float64) - base
            mse = float((diff**2).mean())
            psnr = 10 * np.log10(255**2 / mse) if mse > 0 else float("inf")
            print(f"  render_images.py ({args.workers} w, {variant}) : {n / t_ours:6.1f} frames/s  ({t_ours:.1f} s); "
                  f"ratio {t_base / t_ours:.2f}x; against the baseline's frames (full meshes): PSNR {psnr:.1f} dB, "
                  f"mean |diff| {np.abs(diff).mean():.3f} grey levels, max {np.abs(diff).max():.0f}")


if __name__ == "__main__":
    main()
