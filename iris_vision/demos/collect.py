"""Collect demonstrations into a robomimic-layout file: in parallel, resumable, reproducible.

Attempt k runs the demonstrator with seed `seed * 1_000_003 + k`; the file holds the first
`num_demos` attempts that reached the goal, in attempt order, so the same seed gives the same
file whatever the number of workers. Each finished attempt is saved under `OUT.parts/` (renamed
into place when complete), so an interrupted run redoes no finished attempt.
"""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import h5py

from iris_common.files import atomic_output, check_new_output, output_lock
from iris_vision.data.masks import make_masks
from iris_vision.data.robomimic_hdf5 import DatasetError, Demo, read_demo, write_demo, write_masks
from iris_vision.envs import make_env
from iris_vision.workers import TaskPool

TASKS = ("lift", "can", "graph_reach")
POLICIES = ("scripted", "random")
HANG_TIMEOUT_S = 1800.0  # an attempt (one episode, no rendering) that takes this long is a hung worker: killed, redone


@dataclass(frozen=True)
class CollectSpec:
    task: str = "lift"
    policy: str = "scripted"
    robot: str = "Panda"
    seed: int = 0
    random_steps: int = 40  # length of a random-policy demo

    def attempt_seed(self, k: int) -> int:
        return self.seed * 1_000_003 + k

    def env_args(self) -> dict:
        if self.task == "graph_reach":
            from iris_vision.envs.graph_reach import make_env_args

            return make_env_args()
        from iris_vision.envs.robosuite_tasks import make_env_args

        return make_env_args(self.task, robot=self.robot)


@dataclass
class CollectReport:
    kept: int
    attempted: int
    transitions: int

    @property
    def success_rate(self) -> float:
        return self.kept / max(self.attempted, 1)


# ------------------------------------------------------------------------------------------------
# One attempt (runs in a worker or in-process)
# ------------------------------------------------------------------------------------------------
_worker: dict = {}


def _init_worker(spec: CollectSpec, report=None) -> None:
    _worker.update(spec=spec, env=None)  # `report` (progress, from a TaskPool): attempts report none


def _env(spec: CollectSpec):
    if _worker.get("env") is None:
        _worker["env"] = make_env(spec.env_args())  # no RenderSpec: collection never renders
    return _worker["env"]


def run_attempt(spec: CollectSpec, env, k: int) -> Demo | None:
    seed = spec.attempt_seed(k)
    if spec.policy == "random":
        from iris_vision.demos.random_policy import random_demo

        return random_demo(env, spec.random_steps, seed=seed)
    if spec.task == "graph_reach":
        from iris_vision.demos.graph_reach_demo import graph_reach_demo

        return graph_reach_demo(env, seed)
    if spec.task == "lift":
        from iris_vision.demos.lift_demo import lift_demo

        return lift_demo(env, seed)
    from iris_vision.demos.can_demo import can_demo

    return can_demo(env, seed)


def _attempt(k: int, parts: str) -> tuple[int, int]:
    """Run attempt k and save it to parts/; return (k, its length), length 0 if it failed."""
    spec = _worker["spec"]
    demo = run_attempt(spec, _env(spec), k)
    final = Path(parts) / f"attempt_{k:07d}.h5"
    # The pid in the temporary name: a replacement worker redoing this attempt never shares a file with this one.
    with atomic_output(final, partial=final.with_name(f"{final.name}.{os.getpid()}.tmp")) as tmp, h5py.File(tmp, "w") as f:
        data = f.create_group("data")
        data.attrs["kept"] = demo is not None
        if demo is not None:
            write_demo(data, "demo", demo)
    return k, 0 if demo is None else len(demo)


def _done_attempts(parts: Path) -> dict[int, int]:
    """Finished attempts on disk: index -> length (0 for a failed attempt)."""
    done = {}
    for path in parts.glob("attempt_*.h5"):
        with h5py.File(path, "r") as f:
            done[int(path.stem.split("_")[1])] = int(f["data/demo"].attrs["num_samples"]) if f["data"].attrs["kept"] else 0
    return done


# ------------------------------------------------------------------------------------------------
# Driver
# ------------------------------------------------------------------------------------------------
def collect(spec: CollectSpec, num_demos: int, out: str | os.PathLike, workers: int = 1, progress: bool = True,
            max_attempts_per_demo: int = 5) -> CollectReport:
    """Collect into `out`, which must not exist yet; OUT.lock is held meanwhile, so a second run with
    the same --out stops at once."""
    if spec.task not in TASKS or spec.policy not in POLICIES:
        raise ValueError(f"task must be one of {TASKS} and policy one of {POLICIES}")
    if spec.policy == "random" and spec.task == "graph_reach":
        raise ValueError("--policy random is for the robosuite tasks; Graph Reach has its scripted demonstrator")
    if num_demos < 1 or spec.random_steps < 1:
        raise ValueError(f"{num_demos} demos of {spec.random_steps} steps asked for; fix: ask for at least 1 demo "
                         "(--num-demos) of at least 1 step (--steps)")
    out = check_new_output(out)
    with output_lock(out):
        return _collect(spec, num_demos, out, workers, progress, max_attempts_per_demo)


def _collect(spec: CollectSpec, num_demos: int, out: Path, workers: int, progress: bool,
             max_attempts_per_demo: int) -> CollectReport:
    from landmark.progress import progress_bar

    parts = out.with_name(out.name + ".parts")
    manifest = parts / "manifest.json"
    # Attempt k depends on the spec and k alone: a rerun asking for another number of demos reuses them.
    settings = {"spec": spec.__dict__}
    if manifest.exists() and json.loads(manifest.read_text()).get("spec") != settings["spec"]:
        if list(parts.glob("attempt_*.h5")):
            raise DatasetError(parts, f"holds attempts of an earlier run with other settings ({manifest.read_text()})",
                               f"rerun with those settings to resume it, or delete {parts} to start over")
        shutil.rmtree(parts)  # that run ended before finishing an attempt (a bad setting, say): nothing to keep
    parts.mkdir(parents=True, exist_ok=True)
    manifest.write_text(json.dumps(settings, sort_keys=True))

    done = _done_attempts(parts)
    bar = progress_bar(total=num_demos, desc=f"collect {spec.task}", unit="demo", disable=not progress)

    def kept_prefix() -> list[int]:
        """Attempts 0..j with no gaps; the kept ones among them, in order."""
        kept, k = [], 0
        while k in done and len(kept) < num_demos:
            if done[k]:
                kept.append(k)
            k += 1
        return kept

    pool = None
    if workers > 1:
        # A worker that dies or hangs is replaced and its attempt run again (same seed, same demo).
        pool = TaskPool(workers, _init_worker, (spec,), _attempt, what="collect attempt", hang_timeout_s=HANG_TIMEOUT_S)
    else:
        _init_worker(spec)
    try:
        while len(kept := kept_prefix()) < num_demos:
            bar.update(len(kept) - bar.n)  # update(), not refresh(): off a terminal it redraws only now and then
            first_missing = next(k for k in range(len(done) + 1) if k not in done)
            if first_missing >= num_demos * max_attempts_per_demo:
                raise RuntimeError(f"the {spec.task} demonstrator kept {len(kept)} of {first_missing} attempts; "
                                   "it fails too often to collect the requested demos")
            window = first_missing + 4 * max(workers, 1) + num_demos - len(kept)
            batch = [k for k in range(first_missing, window) if k not in done]
            if pool is None:
                k, length = _attempt(batch[0], str(parts))
            else:  # keep the workers on the earliest attempts not done, one result at a time
                for k in batch:
                    if k not in pool.pending:
                        pool.submit(k, (k, str(parts)))
                k, length = pool.next_result()[1]
            done[k] = length
    finally:
        if pool is not None:
            pool.kill()  # attempts still running are not needed (or the run failed)
        bar.n = min(len(kept_prefix()), num_demos)
        bar.close()

    kept = kept_prefix()
    attempted = max(kept) + 1
    _assemble(out, parts, kept, spec, attempted)
    shutil.rmtree(parts)
    return CollectReport(len(kept), attempted, sum(done[k] for k in kept))


def _assemble(out: Path, parts: Path, kept: list[int], spec: CollectSpec, attempted: int) -> None:
    lengths = []
    room = sum((parts / f"attempt_{k:07d}.h5").stat().st_size for k in kept) + (1 << 20)  # the demos, plus HDF5's metadata
    with atomic_output(out, size=room) as tmp, h5py.File(tmp, "w") as f:
        data = f.create_group("data")
        for i, k in enumerate(kept):
            with h5py.File(parts / f"attempt_{k:07d}.h5", "r") as part:
                demo = read_demo(part, "demo")
            demo.attrs["attempt"] = k
            write_demo(data, f"demo_{i}", demo)
            lengths.append(len(demo))
        data.attrs["total"] = int(sum(lengths))
        data.attrs["env_args"] = json.dumps(spec.env_args(), sort_keys=True)
        data.attrs["demonstrator"] = json.dumps({**spec.__dict__, "kept": len(kept), "attempted": attempted})
        write_masks(f, make_masks([f"demo_{i}" for i in range(len(kept))], lengths, seed=spec.seed))
