"""The worker side of iris_vision.workers.TaskPool: a spawned process serving tasks over its pipe.

Workers do not outlive the parent: they ignore SIGINT (a Ctrl-C reaches the whole process group;
the parent decides), the kernel kills them when the parent dies (Linux PR_SET_PDEATHSIG), and they
exit without a traceback when their pipe breaks.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import pickle
import signal
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


# The messages a worker sends its parent, one per pipe write.
@dataclass(frozen=True)
class Ready:
    """init ran: give me a task."""


@dataclass(frozen=True)
class Fatal:
    """init raised: this worker cannot run tasks."""

    traceback: str


@dataclass(frozen=True)
class Steps:
    """Progress inside the current task, also the heartbeat the parent's hang timeout listens for."""

    k: int


@dataclass(frozen=True)
class Done:
    tid: Any
    result: Any


@dataclass(frozen=True)
class Raised:
    """fn raised: the exception, to re-raise in the parent, and its traceback in the worker."""

    tid: Any
    error: Exception
    traceback: str


def _die_with_parent(parent: int) -> None:
    """Ask the kernel to SIGKILL this process when its parent dies (Linux): a worker orphaned by
    kill -9 of its parent then ends at once and quietly (elsewhere, at its next pipe write). The
    kernel means the parent *thread* that started it, so a pool belongs to one long-lived thread."""
    with contextlib.suppress(OSError, AttributeError):  # not Linux: no prctl
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(0)


def _picklable(e: Exception) -> Exception:
    try:
        pickle.loads(pickle.dumps(e))
        return e
    except Exception:  # noqa: BLE001 - any exception type may fail to pickle; its text still gets through
        return RuntimeError(f"{type(e).__name__}: {e}")


def serve(init: Callable, init_args: tuple, fn: Callable, parent: int, conn) -> None:
    """A worker's life: init(*init_args, report) (which may return a cleanup function), then
    fn(*args) for each task received, until told to stop (None)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent(parent)

    def report(k: int) -> None:
        conn.send(Steps(k))

    try:
        try:
            cleanup = init(*init_args, report)
        except Exception:  # noqa: BLE001 - whatever stops a worker starting is reported, with its traceback
            conn.send(Fatal(traceback.format_exc()))
            return
        conn.send(Ready())
        try:
            while (task := conn.recv()) is not None:
                tid, args = task
                try:
                    result = fn(*args)
                except Exception as e:  # noqa: BLE001 - re-raised in the parent, as multiprocessing.Pool does
                    conn.send(Raised(tid, _picklable(e), traceback.format_exc()))
                    continue
                conn.send(Done(tid, result))
        finally:
            if callable(cleanup):
                cleanup()
    except (BrokenPipeError, ConnectionResetError, EOFError):
        os._exit(0)  # the parent is gone: nobody to report to, and a traceback would only be noise
