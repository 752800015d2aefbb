"""SIGINT and SIGTERM as an exception, so that an interrupted run cleans up and says so.

By default SIGTERM ends Python at once: no `finally` runs, so worker processes are left behind
(a hung one forever) and the exit status does not say why it stopped. Under `handle_interrupts()`
(what `@exits_on_signals` gives a script's main) both signals raise `Interrupted` in the main
thread instead: pools kill their workers while it unwinds, files already finished stay (every
output is written under a temporary name and renamed when complete), and the script exits with
128 + the signal number (130 for SIGINT, 143 for SIGTERM), as a shell reports a signal death.

Code that must not stop halfway through a step (training: a checkpoint saved mid-step would hold
half an update) runs inside `deferred()`: there a signal is only noted, and `check()` at a safe
point raises it.
"""

from __future__ import annotations

import contextlib
import functools
import signal
import sys
import threading
from collections.abc import Callable, Iterator

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupted(BaseException):
    """SIGINT or SIGTERM arrived. A BaseException, so `except Exception` does not swallow it; not a
    KeyboardInterrupt, so that Lightning re-raises it after its teardown instead of sys.exit(1)."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = int(signum)

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name

    @property
    def exit_status(self) -> int:
        return 128 + self.signum

    def __str__(self) -> str:
        return f"interrupted by {self.name}"


_state = {"signum": None, "raised": False, "defer": 0}


def _on_signal(signum: int, frame) -> None:
    if _state["signum"] is not None:
        return  # already stopping: a second Ctrl-C must not break off the cleanup the first one started
    _state["signum"] = signum
    if not _state["defer"]:
        check()


def check() -> None:
    """Raise Interrupted if a signal came and has not been raised yet (the safe points of deferred code)."""
    if _state["signum"] is not None and not _state["raised"]:
        _state["raised"] = True
        raise Interrupted(_state["signum"])


def pending() -> bool:
    """Whether a signal came that check() has yet to raise."""
    return _state["signum"] is not None and not _state["raised"]


def _installed() -> bool:
    return signal.getsignal(signal.SIGTERM) is _on_signal


@contextlib.contextmanager
def handle_interrupts() -> Iterator[None]:
    """Inside, SIGINT and SIGTERM raise Interrupted; the previous handlers come back after."""
    if threading.current_thread() is not threading.main_thread() or _installed():
        yield  # signals reach only the main thread's handlers; nested: the outer block handles them
        return
    _state.update(signum=None, raised=False, defer=0)
    old = {s: signal.signal(s, _on_signal) for s in SIGNALS}
    try:
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """Inside, a signal is only noted (raise it at safe points with check()); it is raised on leaving.
    Outside handle_interrupts() the handlers are installed for the block's duration."""
    with contextlib.ExitStack() as stack:
        if not _installed():
            stack.enter_context(handle_interrupts())
        _state["defer"] += 1
        try:
            yield
        finally:
            _state["defer"] -= 1
        check()


def exits_on_signals(note: str = "") -> Callable:
    """Decorate a script's main(argv) -> status: SIGINT/SIGTERM end it with one line on stderr
    ("interrupted by SIGTERM; <note>") and status 128 + signum, after the cleanup has run."""

    def wrap(main: Callable[..., int]) -> Callable[..., int]:
        @functools.wraps(main)
        def run(*args, **kwargs) -> int:
            try:
                with handle_interrupts():
                    return main(*args, **kwargs)
            except Interrupted as e:
                print(f"{e}{'; ' + note if note else ''}", file=sys.stderr, flush=True)
                return e.exit_status

        return run

    return wrap
