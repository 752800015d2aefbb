"""Render every demo's states of a robomimic-layout file to frames, in parallel, resumably.

Each worker process keeps one environment and one GL context for its whole life
(`hard_reset=False`, no context rebuilds: that is where corrupt read-backs were seen). A finished
demo's frames are saved, compressed, to `OUT.parts/<demo>.h5` under a temporary name and renamed, so an
interrupted run (Ctrl-C, kill -9) redoes no finished demo; when all demos are done the output
file is assembled under `OUT.partial` and renamed to OUT. The input file is only ever read.
Workers run in an iris_vision.workers.TaskPool: a worker that dies or hangs is replaced and its
demo rendered again, so a lost worker never leaves the run waiting.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from iris_common.files import atomic_output, check_new_output, output_lock
from iris_vision.data.checks import env_for_file, load_demo_model
from iris_vision.data.robomimic_hdf5 import DatasetError, check_readable, demo_names, open_dataset, read, write_array
from iris_vision.render.renderer import RenderSpec

PROGRESS_EVERY = 10  # frames between progress ticks from a worker
HANG_TIMEOUT_S = 600.0  # a worker silent this long (ten frames take well under a second) is killed; its demo is redone


@dataclass
class RenderReport:
    demos: int
    frames: int
    rendered_demos: int  # demos rendered by this run (the rest came from an earlier, interrupted run)
    rerenders: int
    seconds: float

    @property
    def fps(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else float("nan")


def parts_dir(out: str | os.PathLike) -> Path:
    out = Path(out)
    return out.with_name(out.name + ".parts")


# ------------------------------------------------------------------------------------------------
# Worker side
# ------------------------------------------------------------------------------------------------
_worker: dict = {}


def _init_worker(src: str, spec: RenderSpec, backend: str, threads: int | None, progress) -> None:
    if threads is not None:
        os.environ.setdefault("LP_NUM_THREADS", str(threads))  # llvmpipe rasteriser threads
    from iris_vision.gl_backend import use_backend

    use_backend(backend)  # the parent probed it
    _worker.update(src=src, spec=spec, progress=progress, env=None)


def _worker_env(env_args: dict):
    if _worker["env"] is None:  # unknown env or robot: a DatasetError
        _worker["env"] = env_for_file(_worker["src"], env_args, render=_worker["spec"])
    return _worker["env"]


def _render_demo(name: str, out_dir: str) -> tuple[str, int, int]:
    """Render one demo to `out_dir/<name>.h5`; return (name, frames, re-renders)."""
    with h5py.File(_worker["src"], "r") as f:
        env_args = json.loads(f["data"].attrs["env_args"])
        g = f["data"][name]
        states = read(g["states"])
        actions = read(g["actions"])
        model_file = g.attrs.get("model_file")
        has_next = "next_obs" in g
        final_state = g.attrs.get("final_state")
    env = _worker_env(env_args)
    before = env.rerenders
    load_demo_model(env, _worker["src"], name, model_file, states)  # a model that does not compile, states of another model
    env.reset_to(model_file, states[0])
    size = _worker["spec"].size
    frames = np.empty((len(states), size, size, 3), np.uint8)
    for t, state in enumerate(states):
        env.set_state(state)
        frames[t] = env.render()
        if _worker["progress"] is not None and (t + 1) % PROGRESS_EVERY == 0:
            _worker["progress"](PROGRESS_EVERY)
    arrays = {"obs": frames}
    if has_next:
        # next_obs[t] is obs[t+1]; the last is the state after the last action: the demo's recorded
        # final_state (our demonstrators keep it), else, as robomimic does, the last action replayed,
        # which only approximates it (the controller's and the integrator's history is not in `states`).
        if final_state is not None:
            env.set_state(final_state)
        else:
            env.set_state(states[-1])
            env.step(actions[-1])
        arrays["next_obs"] = np.concatenate([frames[1:], env.render()[None]], axis=0)
    if _worker["progress"] is not None:
        _worker["progress"](len(states) % PROGRESS_EVERY)
    # Compressed here, in parallel; assembly then copies the compressed chunks as they are.
    final = Path(out_dir) / f"{name}.h5"
    # The pid in the temporary name: a replacement worker redoing this demo never shares a file with this one.
    room = sum(a.nbytes for a in arrays.values()) + (1 << 20)  # compressed frames take less, plus HDF5's own metadata
    with (atomic_output(final, partial=final.with_name(f"{name}.{os.getpid()}.tmp"), size=room) as tmp,
          h5py.File(tmp, "w") as part):
        for member, images in arrays.items():
            write_array(part, member, images)
    return name, len(states), env.rerenders - before


# ------------------------------------------------------------------------------------------------
# Driver
# ------------------------------------------------------------------------------------------------
def _check_parts_match(parts: Path, manifest: dict) -> None:
    """Resume from `parts` only if its frames were made with these settings from this input.

    Frames of another camera or size, or of another input file, are an interrupted run's work and
    are kept (the run is refused) unless nothing was finished. Frames of an earlier version of the
    same input are discarded: that run failed on the file, or the file was corrected since, so the
    corrected command starts afresh instead of being told to delete the folder."""
    path = parts / "manifest.json"
    if path.exists():
        old = json.loads(path.read_text())
        finished = sorted(parts.glob("*.h5"))
        changed = sorted(k for k in set(old) | set(manifest) if old.get(k) != manifest.get(k))
        if changed and finished and not set(changed) <= {"src_size", "src_mtime"}:
            raise DatasetError(parts, f"holds {len(finished)} demos' frames of an earlier run with other settings "
                               f"({', '.join(f'{k}: {old.get(k)} -> {manifest.get(k)}' for k in changed)})",
                               f"rerun with the earlier settings to resume it, or delete {parts} to start over")
        if changed:
            if finished:
                print(f"note: {manifest['src']} changed since {parts} was begun; rendering its {len(finished)} "
                      "finished demos again", file=sys.stderr)
            shutil.rmtree(parts)
    parts.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(manifest, sort_keys=True))


def render_dataset(
    src: str | os.PathLike,
    out: str | os.PathLike,
    spec: RenderSpec = RenderSpec(),
    workers: int = 1,
    backend: str = "auto",
    progress: bool = True,
) -> RenderReport:
    """Render `obs/<camera>_image` (and `next_obs/...` where present) for every demo of `src` into `out`."""
    src, out = Path(src).resolve(), Path(out).resolve()
    check_new_output(out, inputs=[src])
    with output_lock(out):
        return _render_dataset(src, out, spec, workers, backend, progress)


def _render_dataset(src: Path, out: Path, spec: RenderSpec, workers: int, backend: str, progress: bool) -> RenderReport:
    with open_dataset(src, require_states=True) as f:
        names = demo_names(f)
        lengths = {n: len(f["data"][n]["states"]) for n in names}
        # The output carries every array of the input as it is stored: a damaged chunk would be copied on.
        check_readable(f, names)
    parts = parts_dir(out)
    stat = src.stat()
    _check_parts_match(parts, {"src": str(src), "src_size": stat.st_size, "src_mtime": stat.st_mtime_ns, "spec": spec.to_dict()})
    todo = [n for n in names if not (parts / f"{n}.h5").exists()]
    todo.sort(key=lambda n: -lengths[n])  # longest first balances the workers

    start = time.time()
    rerenders = 0
    total_frames = sum(lengths.values())
    bar = _progress_bar(total_frames - sum(lengths[n] for n in todo), total_frames, progress)
    if todo:
        workers = max(1, min(workers, len(todo)))
        if workers == 1:
            _init_worker(str(src), spec, backend, None, None)
            for n in todo:
                _, frames, rr = _render_demo(n, str(parts))
                rerenders += rr
                bar.update(frames)
        else:
            rerenders = _render_in_pool(src, parts, spec, backend, todo, workers, bar)
    bar.close()
    _assemble(src, out, parts, names, spec)
    shutil.rmtree(parts)
    return RenderReport(len(names), total_frames, len(todo), rerenders, time.time() - start)


def _progress_bar(initial: int, total: int, enabled: bool):
    from landmark.progress import progress_bar

    return progress_bar(total=total, initial=initial, unit="frame", desc="render", disable=not enabled, smoothing=0.1)


def _render_in_pool(src: Path, parts: Path, spec: RenderSpec, backend: str, todo: list[str], workers: int, bar) -> int:
    """Render `todo` in worker processes. A worker that dies (GL segfault, OOM kill) or hangs costs
    nothing finished: its demo is rendered again by a new worker (the frames are the same), and a
    demo that loses its worker twice ends the run with WorkerError instead of waiting forever."""
    from iris_vision.workers import TaskPool

    # llvmpipe rasteriser threads per worker; with a core or less each, 0 (rasterise in the calling
    # thread) measured ~3 % faster than 1, which oversubscribes the cores.
    cores = (os.cpu_count() or 1) // workers
    threads = cores if cores > 1 else 0
    rerenders = 0
    with TaskPool(workers, _init_worker, (str(src), spec, backend, threads), _render_demo, what="render",
                  hang_timeout_s=HANG_TIMEOUT_S, on_progress=bar.update) as pool:
        for name in todo:
            pool.submit(name, (name, str(parts)))
        while pool.pending:
            _, (_, _, rr) = pool.next_result()
            rerenders += rr
    return rerenders


def _assemble(src: Path, out: Path, parts: Path, names: list[str], spec: RenderSpec) -> None:
    key = f"{spec.camera}_image"
    # The input and the frames, copied chunk by chunk as they are, plus HDF5's own metadata.
    room = src.stat().st_size + sum(p.stat().st_size for p in parts.glob("*.h5")) + (1 << 20)
    with atomic_output(out, size=room) as tmp, h5py.File(src, "r") as fin, h5py.File(tmp, "w") as fout:
        for k, v in fin.attrs.items():
            fout.attrs[k] = v
        for top in fin:
            if top != "data":
                fin.copy(fin[top], fout, name=top)
        data = fout.create_group("data")
        for k, v in fin["data"].attrs.items():
            data.attrs[k] = v
        data.attrs["render_spec"] = json.dumps(spec.to_dict(), sort_keys=True)
        for name in names:
            g_in = fin["data"][name]
            g_out = data.create_group(name)
            for k, v in g_in.attrs.items():
                g_out.attrs[k] = v
            for member in g_in:
                if member in ("obs", "next_obs"):
                    sub = g_out.create_group(member)
                    for k in g_in[member]:
                        if k != key:
                            g_in.copy(g_in[member][k], sub, name=k)
                else:
                    g_in.copy(g_in[member], g_out, name=member)
            with h5py.File(parts / f"{name}.h5", "r") as part:
                for member in part:
                    part.copy(part[member], g_out.require_group(member), name=key)
