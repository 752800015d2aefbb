"""Evaluation groups in worker processes (iris_vision.workers.TaskPool), each with its own environments and GL context.

The parent hands one group at a time to an idle worker and so always knows what each worker is
running: if a worker dies (segfault, OOM kill), that group's episodes are recorded with an error,
a new worker takes its place, and the evaluation goes on. So it goes for a worker that sends
nothing for `hang_timeout_s` (it reports progress every rollout.PROGRESS_EVERY steps), which is
killed, and for an exception inside an episode. An interruption (iris_vision.interrupts: SIGINT,
SIGTERM) kills the workers before it goes on. The pool knows only a runner factory: a picklable
callable that builds, in the worker, an object whose run(items, on_steps) returns a GroupResult.
"""

from __future__ import annotations

import os
from collections.abc import Callable

from iris_vision.eval.config import EvaluationError
from iris_vision.eval.rollout import GroupResult, Runner, error_results
from iris_vision.workers import Lost, TaskPool, WorkerError

STARTUP_S = 120.0  # at least this long for a worker to load its policy and build its first environment

_runner: dict = {}  # in a worker process: its Runner and its progress report function


def _init_worker(factory: Callable[[], Runner], workers: int, backend: str, report: Callable[[int], None]) -> Callable:
    # One thread each: the parallelism is the worker processes (oversubscribed cores run ~3x slower).
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    cores = (os.cpu_count() or 1) // max(workers, 1)
    os.environ.setdefault("LP_NUM_THREADS", str(cores if cores > 1 else 0))  # llvmpipe rasteriser threads
    from iris_vision.gl_backend import use_backend

    use_backend(backend)  # the parent probed it
    import torch

    torch.set_num_threads(1)
    runner = factory()
    runner.ensure_envs(1)
    _runner.update(runner=runner, report=report)
    return runner.close_envs


def _run_in_worker(items: list[tuple[int, int]]) -> GroupResult:
    return _runner["runner"].run(items, _runner["report"])


def run_pool(factory: Callable[[], Runner], groups: list[list[tuple[int, int]]], workers: int, backend: str,
             hang_timeout_s: float | None, on_group: Callable[[int, GroupResult], None],
             on_steps: Callable[[int], None]) -> None:
    """Run `groups` in up to `workers` processes, calling on_group(group id, result) as each ends: a
    worker that dies or hangs costs its group (its episodes become errors) and a new worker takes the next."""
    try:
        with TaskPool(min(workers, len(groups)), _init_worker, (factory, workers, backend), _run_in_worker,
                      what="evaluation", redo=False, hang_timeout_s=hang_timeout_s, startup_s=STARTUP_S,
                      on_progress=on_steps) as pool:
            for gid, items in enumerate(groups):
                pool.submit(gid, (items,))
            while pool.pending:
                gid, out = pool.next_result()
                if isinstance(out, Lost):
                    out = GroupResult(error_results(groups[gid], f"worker process {out.why} during this episode's group"))
                elif out.traceback:
                    print(f"\nepisodes {[r.index for r in out.episodes]} raised:\n{out.traceback}", flush=True)
                on_group(gid, out)
    except WorkerError as e:
        raise EvaluationError(str(e)) from None
