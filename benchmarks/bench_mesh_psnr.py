#!/usr/bin/env python
"""Simplified meshes and the cached reflection against robosuite's drawing: PSNR per task and camera,
triangles, and render time.

    python benchmarks/bench_mesh_psnr.py [--tasks lift can] [--cameras frontview_framed frontview]
        [--demos 3] [--states 8] [--seed 0] [--timing-frames 100]

States: `--states` evenly spaced states of each of the first `--demos` successful scripted demos
(collect's attempts from `--seed`). Each state is rendered four ways: full meshes with the floor's
reflection drawn (`fast=False`, robosuite's frame, the reference); `uniform`, every mesh simplified
to `--max-error-mm` (`RenderSpec.mesh_detail: uniform`, the budgets before per-mesh factors were
added), reflection drawn; `scaled`, per-mesh budgets, reflection drawn; and `scaled+cached`, the
renderer's default (`RenderSpec.reflection: cached`). Printed per task and camera: PSNR of each
frame against the reference (min / mean over the states), the drawn visual triangles, and
milliseconds of CPU per frame (`render()` alone, process CPU time, which counts llvmpipe's threads
and stays meaningful on a loaded machine) over `--timing-frames` frames, the variants taking turns
frame by frame in this one process. LP_NUM_THREADS is 1 unless set. Then the meshes whose triangle
count `error_scale` changed.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("LP_NUM_THREADS", "1")  # llvmpipe rasteriser threads; read when the GL context is made

import numpy as np  # noqa: E402

from iris_vision.gl_backend import ensure_backend  # noqa: E402

ensure_backend()  # MUJOCO_GL must be set before mujoco is imported

import mujoco  # noqa: E402

from iris_vision.demos.collect import CollectSpec, run_attempt  # noqa: E402
from iris_vision.envs.robosuite_env import RobosuiteEnv  # noqa: E402
from iris_vision.render.cameras import with_camera  # noqa: E402
from iris_vision.render.renderer import GEOM_GROUPS, RenderSpec, SceneRenderer  # noqa: E402


def scripted_states(env: RobosuiteEnv, task: str, seed: int, demos: int, states: int) -> list[tuple[str, np.ndarray]]:
    """(model_file, state) pairs: `states` evenly spaced states of each of the first `demos` successful attempts."""
    spec, out, k = CollectSpec(task=task, seed=seed), [], 0
    while len(out) < demos * states:
        demo = run_attempt(spec, env, k)
        k += 1
        if demo is not None:
            idx = np.linspace(0, len(demo.states) - 1, states).round().astype(int)
            out += [(demo.model_file, demo.states[i]) for i in idx]
    return out


def drawn_triangles(model: mujoco.MjModel) -> int:
    """Visual triangles a frame draws: each shown mesh geom's mesh, counted once per geom."""
    shown = [g for g in range(model.ngeom)
             if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH and GEOM_GROUPS[model.geom_group[g]]]
    return int(sum(model.mesh_facenum[model.geom_dataid[g]] for g in shown))


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = ((a.astype(np.float64) - b) ** 2).mean()
    return float("inf") if mse == 0 else float(10 * np.log10(255**2 / mse))


def measure(env: RobosuiteEnv, states: list, camera: str, max_error_mm: float, timing_frames: int) -> dict:
    if any(model_file != states[0][0] for model_file, _ in states):
        raise ValueError("the demos' states belong to different models; this benchmark renders one model per task")
    env.reset_to(*states[0])
    xml = with_camera(env.model_xml(), env.env_args["env_name"], camera)
    specs = {
        "full": RenderSpec(camera=camera, fast=False),
        "uniform": RenderSpec(camera=camera, max_error_mm=max_error_mm, mesh_detail="uniform", reflection="drawn"),
        "scaled": RenderSpec(camera=camera, max_error_mm=max_error_mm, reflection="drawn"),
        "scaled+cached": RenderSpec(camera=camera, max_error_mm=max_error_mm),
    }
    renderers = {name: SceneRenderer(xml, spec) for name, spec in specs.items()}

    def show(i: int) -> None:
        env.reset_to(*states[i % len(states)])
        for r in renderers.values():
            r.sync(env.env.sim.model._model, env.env.sim.data._data)

    scores = {name: [] for name in renderers if name != "full"}
    for i in range(len(states)):
        show(i)
        full = renderers["full"].render()
        for name in scores:
            scores[name].append(psnr(renderers[name].render(), full))
    cpu = dict.fromkeys(scores, 0.0)
    for i in range(timing_frames):
        show(i)
        for name in sorted(cpu, reverse=i % 2 == 1):  # take turns first, so neither gains from going second
            start = time.process_time()
            renderers[name].render()
            cpu[name] += time.process_time() - start
    out = {name: {"min": min(s), "mean": float(np.mean(s)), "tris": drawn_triangles(renderers[name].model),
                  "ms": 1000 * cpu[name] / timing_frames} for name, s in scores.items()}
    out["full_tris"] = drawn_triangles(renderers["full"].model)
    out["changed"] = {
        mujoco.mj_id2name(renderers["scaled"].model, mujoco.mjtObj.mjOBJ_MESH, m): (int(a), int(b))
        for m, (a, b) in enumerate(zip(renderers["uniform"].model.mesh_facenum, renderers["scaled"].model.mesh_facenum))
        if a != b
    }
    for r in renderers.values():
        r.close()
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tasks", nargs="+", default=["lift", "can"])
    p.add_argument("--cameras", nargs="+", default=["frontview_framed", "frontview"])
    p.add_argument("--demos", type=int, default=3)
    p.add_argument("--states", type=int, default=8, help="per demo")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-error-mm", type=float, default=2.0)
    p.add_argument("--timing-frames", type=int, default=100, help="per variant, task and camera")
    args = p.parse_args()

    print(f"load average {os.getloadavg()[0]:.2f}, LP_NUM_THREADS={os.environ['LP_NUM_THREADS']}")
    print(f"{'task':5s} {'camera':17s} {'variant':13s} {'PSNR min':>8s} {'mean':>6s} {'triangles':>10s} {'ms/frame':>9s}")
    changed = {}
    for task in args.tasks:
        env = RobosuiteEnv(CollectSpec(task=task).env_args())
        states = scripted_states(env, task, args.seed, args.demos, args.states)
        for camera in args.cameras:
            res = measure(env, states, camera, args.max_error_mm, args.timing_frames)
            print(f"{task:5s} {camera:17s} {'full':13s} {'':>8s} {'':>6s} {res['full_tris']:10d}")
            for name in ("uniform", "scaled", "scaled+cached"):
                r = res[name]
                print(f"{task:5s} {camera:17s} {name:13s} {r['min']:8.2f} {r['mean']:6.2f} {r['tris']:10d} {r['ms']:9.2f}")
            changed.update(res["changed"])
        env.close()
    print("meshes `error_scale` changed (triangles, uniform -> scaled):")
    for name, (a, b) in sorted(changed.items()):
        print(f"  {name:28s} {a:6d} -> {b:6d}")


if __name__ == "__main__":
    main()
