"""Evaluation groups in worker processes (iris_vision.workers.TaskPool), each with its own environments and GL context.

The parent hands one group at a time to an idle worker and so always knows what each worker is
running: if a worker dies (segfault, OOM kill), that group's episodes are recorded with an error,
a new worker takes its place, and the evaluation goes on. So it goes for a worker that sends
nothing for `hang_timeout_s` (it reports progress every PROGRESS_EVERY steps), which is killed,
and for an exception inside an episode. An interruption (iris_vision.interrupts: SIGINT, SIGTERM)
kills the workers before it goes on.
"""

from __future__ import annotations

import os
import traceback
from typing import Callable

from iris_vision.eval.config import EvalConfig, EvaluationError
from iris_vision.eval.rollout import PolicySource, Runner, error_results

STARTUP_S = 120.0  # at least this long for a worker to load its policy and build its first environment

_runner: dict = {}  # in a worker process: its Runner and its progress report function


def _init_worker(source: PolicySource, env_args: dict, cfg: EvalConfig, horizon: int, backend: str, report) -> Callable:
    # One thread each: the parallelism is the worker processes (oversubscribed cores run ~3x slower).
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    cores = (os.cpu_count() or 1) // max(cfg.workers, 1)
    os.environ.setdefault("LP_NUM_THREADS", str(cores if cores > 1 else 0))  # llvmpipe rasteriser threads
    from iris_vision.gl_backend import use_backend

    use_backend(backend)  # the parent probed it
    import torch

    torch.set_num_threads(1)
    runner = Runner(source, env_args, cfg, horizon)
    runner.ensure_envs(1)
    _runner.update(runner=runner, report=report)
    return runner.close_envs


def _run_in_worker(items: list[tuple[int, int]]) -> tuple:
    """One group in a worker: (results, traces, sheet rows, traceback or None); an exception inside
    an episode makes the group's results errors, not the worker's end."""
    runner = _runner["runner"]
    try:
        return (*runner.run(items, _runner["report"]), None)
    except Exception as e:  # noqa: BLE001 - whatever an episode raises is recorded in its results
        runner.close_envs()  # an env that raised may be in any state: start the next group on fresh ones
        return error_results(items, f"{type(e).__name__}: {e}"), {}, {}, traceback.format_exc()


def run_pool(source, env_args, cfg: EvalConfig, horizon: int, backend: str, groups: list, finish, tick) -> None:
    """The groups in worker processes (iris_vision.workers): a worker that dies or hangs costs its
    group (its episodes become errors) and a new worker takes the next group."""
    from iris_vision.workers import Lost, TaskPool, WorkerError

    try:
        with TaskPool(min(cfg.workers, len(groups)), _init_worker, (source, env_args, cfg, horizon, backend), _run_in_worker,
                      what="evaluation", redo=False, hang_timeout_s=cfg.hang_timeout_s, startup_s=STARTUP_S,
                      on_progress=tick) as pool:
            for gid, items in enumerate(groups):
                pool.submit(gid, (items,))
            while pool.pending:
                gid, out = pool.next_result()
                if isinstance(out, Lost):
                    finish(gid, error_results(groups[gid], f"worker process {out.why} during this episode's group"), {}, {})
                    continue
                results, traces, sheet, tb = out
                if tb:
                    print(f"\nepisodes {[r.index for r in results]} raised:\n{tb}", flush=True)
                finish(gid, results, traces, sheet)
    except WorkerError as e:
        raise EvaluationError(str(e)) from None

