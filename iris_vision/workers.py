"""Worker processes that never leave their parent waiting: spawned, one pipe each.

multiprocessing.Pool loses a job whose worker dies (segfault in GL, OOM kill): the job never
completes and the parent waits forever. Here the parent hands one task at a time to an idle
worker over that worker's own pipe, so it always knows what each worker holds. A worker that dies
shows as EOF on its pipe; one that sends nothing for `hang_timeout_s` (workers report progress
with `report(k)`) is killed. Either way its task is lost, and the pool runs it again in a new
worker (`redo=True`: rendering and collection, whose tasks are deterministic) or returns it as
`Lost` (the evaluator records its episodes as errors). A task that keeps killing its worker, or
workers that keep dying before taking a task, end the run with WorkerError, never a hang.

Workers do not outlive the parent: they ignore SIGINT (a Ctrl-C reaches the whole process group;
the parent decides), the kernel kills them when the parent dies (Linux PR_SET_PDEATHSIG), they
exit without a traceback when their pipe breaks, and a pool left by an exception (Interrupted
included) kills them before the exception goes on.
"""

from __future__ import annotations

import collections
import contextlib
import multiprocessing as mp
import multiprocessing.connection
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from iris_vision import interrupts
from iris_vision.worker_process import Done, Fatal, Raised, Ready, Steps, serve

STARTING, IDLE = object(), object()  # what a worker holds before its first task, and between tasks


class WorkerError(RuntimeError):
    """The pool cannot go on: a worker could not start, workers keep dying, or one task keeps killing its worker."""


class RemoteTraceback(Exception):
    """A worker's traceback: the cause of the worker's exception, re-raised in the parent."""

    def __str__(self) -> str:
        return "\n" + self.args[0]


@dataclass(frozen=True)
class Lost:
    """The result of a task whose worker died or hung, from a pool made with redo=False."""

    why: str


# ------------------------------------------------------------------------------------------------
# Parent side (the worker side: iris_vision.worker_process)
# ------------------------------------------------------------------------------------------------
class TaskPool:
    """Up to `workers` spawned processes running fn(*args) for submitted tasks, one at a time each.

        with TaskPool(2, init, (path,), fn, what="render demo") as pool:
            for name in names:
                pool.submit(name, (name,))
            while pool.pending:
                name, result = pool.next_result()

    Workers start as tasks need them. Leaving the block normally stops them; leaving it by an
    exception kills them. An exception raised by fn in a worker is raised by next_result()."""

    def __init__(self, workers: int, init: Callable, init_args: tuple, fn: Callable, *, what: str = "task",
                 redo: bool = True, retries: int = 1, hang_timeout_s: float | None = 600.0, startup_s: float = 120.0,
                 on_progress: Callable[[int], None] | None = None, max_idle_deaths: int = 2):
        self.ctx = mp.get_context("spawn")  # a forked child would inherit the parent's GL state and threads
        self.n = max(1, int(workers))
        self.args = (init, init_args, fn, os.getpid())
        self.what, self.redo, self.retries = what, redo, retries
        self.hang_timeout_s, self.startup_s = hang_timeout_s, startup_s
        self.on_progress, self.max_idle_deaths = on_progress, max_idle_deaths
        self.procs: dict[Any, Any] = {}  # worker pipe -> process
        self.holds: dict[Any, Any] = {}  # worker pipe -> the task id it runs, STARTING or IDLE
        self.heard: dict[Any, float] = {}  # worker pipe -> when it last sent anything
        self.tasks: dict[Any, tuple] = {}  # task id -> args, from submit() until next_result() returns it
        self.queue: collections.deque = collections.deque()  # task ids waiting for a worker
        self.ready: collections.deque = collections.deque()  # (task id, result) not yet returned
        self.losses: collections.Counter = collections.Counter()  # task id -> workers lost while running it
        self.idle_deaths = 0

    @property
    def pending(self):
        """Ids of the tasks submitted whose results next_result() has not returned yet."""
        return self.tasks.keys()

    def submit(self, tid: Any, args: tuple) -> None:
        if tid in self.tasks:
            raise ValueError(f"{self.what} {tid!r} is already pending")
        self.tasks[tid] = args
        self.queue.append(tid)
        self._top_up()
        self._hand_out()

    def next_result(self) -> tuple[Any, Any]:
        """(task id, fn's result) for the next task to finish; with redo=False, Lost for a lost task."""
        while not self.ready:
            if not self.tasks:
                raise RuntimeError("next_result() with no task pending")
            self._poll(timeout=1.0)
        tid, result = self.ready.popleft()
        del self.tasks[tid]
        return tid, result

    def __enter__(self) -> TaskPool:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.kill()

    def close(self) -> None:
        """Tell every worker to stop, and wait for them (a straggler is killed after 10 s)."""
        for conn in self.procs:
            with contextlib.suppress(OSError):
                conn.send(None)
        self._reap(10.0)

    def kill(self) -> None:
        """End every worker now (SIGTERM, then SIGKILL for one still there after 2 s)."""
        for proc in self.procs.values():
            proc.terminate()
        self._reap(2.0)

    # --------------------------------------------------------------------------------------------
    def _spawn(self) -> None:
        parent, child = self.ctx.Pipe()
        proc = self.ctx.Process(target=serve, args=(*self.args, child), daemon=True)
        proc.start()
        child.close()
        self.procs[parent], self.holds[parent], self.heard[parent] = proc, STARTING, time.monotonic()

    def _top_up(self) -> None:
        """Start workers while there are fewer than n and more queued tasks than workers to take them."""
        free = sum(h is STARTING or h is IDLE for h in self.holds.values())
        while len(self.holds) < self.n and len(self.queue) > free:
            self._spawn()
            free += 1

    def _hand_out(self) -> None:
        for conn in [c for c, held in self.holds.items() if held is IDLE]:
            if not self.queue:
                return
            if self.holds.get(conn) is IDLE:  # still idle: _give() may have lost a worker and handed out again
                self._give(conn)

    def _give(self, conn) -> None:
        """The next queued task to this worker, or none (it waits, idle)."""
        if not self.queue:
            self.holds[conn] = IDLE
            return
        tid = self.queue.popleft()
        self.holds[conn], self.heard[conn] = tid, time.monotonic()
        try:
            conn.send((tid, self.tasks[tid]))
        except OSError:  # it died since its last message
            self._lost(conn, "died")

    def _poll(self, timeout: float) -> None:
        for conn in mp.connection.wait(list(self.holds), timeout):
            if conn not in self.holds:
                continue  # retired while an earlier message was handled
            try:
                msg = conn.recv()
            except (EOFError, OSError):  # the worker is gone
                self._lost(conn, "died")
                continue
            self.heard[conn] = time.monotonic()
            if isinstance(msg, Steps):
                if self.on_progress is not None:
                    self.on_progress(msg.k)
            elif isinstance(msg, Ready):
                self._give(conn)
            elif isinstance(msg, Done):
                self.ready.append((msg.tid, msg.result))
                self._give(conn)
            elif isinstance(msg, Raised):
                raise msg.error from RemoteTraceback(msg.traceback)
            elif isinstance(msg, Fatal):
                raise WorkerError(f"{self.what} worker could not start:\n{msg.traceback}")
        self._check_hangs()
        interrupts.check()  # in deferred code (training-time evaluations), a signal is raised here

    def _check_hangs(self) -> None:
        if not self.hang_timeout_s:
            return
        now = time.monotonic()
        for conn, held in list(self.holds.items()):
            # a starting worker gets at least startup_s to import, load and build its environment
            limit = max(self.hang_timeout_s, self.startup_s) if held is STARTING else self.hang_timeout_s
            if held is not IDLE and now - self.heard[conn] > limit:
                self._lost(conn, f"hung (silent for {now - self.heard[conn]:.0f} s, hang_timeout_s {self.hang_timeout_s:g})",
                           kill=True)

    def _lost(self, conn, why: str, kill: bool = False) -> None:
        """A worker that died or hung: its task is run again, returned as Lost, or ends the run."""
        held = self.holds.pop(conn)
        self.heard.pop(conn)
        proc = self.procs.pop(conn)
        conn.close()
        if kill:
            proc.kill()
        proc.join(timeout=5)
        why = f"{why} (exit code {proc.exitcode})"
        if held is STARTING or held is IDLE:
            self.idle_deaths += 1
            if self.idle_deaths > self.max_idle_deaths:
                raise WorkerError(f"{self.what} workers keep dying before taking a task (the last one {why})")
        else:
            self.losses[held] += 1
            if not self.redo:
                self.ready.append((held, Lost(why)))
            elif self.losses[held] > self.retries:
                raise WorkerError(f"{self.what} {held!r} lost its worker {self.losses[held]} times (the last one {why}); "
                                  "it may be what kills it: fewer workers if it is memory")
            else:
                print(f"{self.what} {held!r}: its worker {why}; running it again in a new worker", file=sys.stderr, flush=True)
                self.queue.appendleft(held)
        self._top_up()
        self._hand_out()

    def _reap(self, wait_s: float) -> None:
        deadline = time.monotonic() + wait_s
        for conn, proc in self.procs.items():
            proc.join(timeout=max(0.0, deadline - time.monotonic()))
            if proc.is_alive():
                proc.kill()
                proc.join(timeout=5)
            conn.close()
        self.procs.clear()
        self.holds.clear()
        self.heard.clear()
