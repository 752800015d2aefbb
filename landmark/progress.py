"""Progress bars that stay small in a log file.

On a terminal a bar redraws in place, so frequent redraws cost nothing. Redirected to a file (a
`run.sh > log` run, CI, nohup), every redraw is another line: a night's run made about 1 MB of
bar redraws. So when stderr (where tqdm and Lightning draw) is not a terminal, tqdm bars redraw at
most once per NON_TTY_INTERVAL_S, and Lightning's bar is replaced by one plain line per interval.

It lives in landmark/ because that is the lower package: iris_vision imports landmark, never the
reverse, and both draw bars.
"""

from __future__ import annotations

import functools
import sys
import time
from typing import Any

NON_TTY_INTERVAL_S = 30.0  # seconds between redraws (tqdm) or lines (Lightning) when stderr is not a terminal


def on_terminal() -> bool:
    """Whether stderr is a terminal (a closed or replaced stream without isatty counts as not)."""
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


def progress_bar(iterable: Any = None, **kwargs: Any):
    """tqdm(iterable, **kwargs), redrawn at most every NON_TTY_INTERVAL_S when stderr is not a terminal.

    Rate limiting needs redraws to go through update() (or iteration): bar.refresh() and
    set_postfix(refresh=True) redraw at once whatever the interval."""
    from tqdm import tqdm

    if not on_terminal():
        # maxinterval too: tqdm's monitor thread otherwise forces a redraw every 10 s
        kwargs.setdefault("mininterval", NON_TTY_INTERVAL_S)
        kwargs.setdefault("maxinterval", NON_TTY_INTERVAL_S)
    return tqdm(iterable, **kwargs)


def lightning_progress(enabled: bool = True, refresh_rate: int = 1) -> list:
    """The progress callback for a Lightning Trainer's `callbacks` (pass enable_progress_bar=enabled):
    Lightning's tqdm bar on a terminal, else one line per NON_TTY_INTERVAL_S (Lightning's bar
    redraws with refresh(), which no tqdm interval limits); [] when not enabled."""
    if not enabled:
        return []
    if on_terminal():
        from lightning.pytorch.callbacks import TQDMProgressBar

        return [TQDMProgressBar(refresh_rate=refresh_rate)]
    return [_line_progress()()]


@functools.cache
def _line_progress() -> type:
    """LineProgress, defined on first use so that importing this module does not import Lightning."""
    from lightning.pytorch.callbacks.progress.progress_bar import ProgressBar

    class LineProgress(ProgressBar):
        """One line to stderr every `interval_s` while training, and one at the end: step, rate, metrics.

        A line's rate is over the steps since the line before, and the time left is read from it, so a
        pause (a SIGSTOP, another job) shows in the next line and is gone from the one after; the final
        line gives the whole run's rate."""

        def __init__(self, interval_s: float = NON_TTY_INTERVAL_S):
            super().__init__()
            self.interval_s = interval_s
            self.enabled = True
            self._start = self._last = 0.0
            self._first_step = self._last_step = 0

        def disable(self) -> None:
            self.enabled = False

        def enable(self) -> None:
            self.enabled = True

        def on_train_start(self, trainer, pl_module) -> None:
            self._start = self._last = time.monotonic()
            self._first_step = self._last_step = trainer.global_step

        def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx: int) -> None:
            if self.enabled and time.monotonic() - self._last >= self.interval_s:
                self._line(trainer, pl_module, final=False)

        def on_train_end(self, trainer, pl_module) -> None:
            if self.enabled:
                self._line(trainer, pl_module, final=True)

        def _line(self, trainer, pl_module, final: bool) -> None:
            now, steps = time.monotonic(), trainer.global_step
            has_total = bool(trainer.max_steps and trainer.max_steps > 0)
            if final:
                rate = (steps - self._first_step) / max(now - self._start, 1e-9)
                pace = f"{rate:.1f} steps/s over the run"
            else:
                rate = (steps - self._last_step) / max(now - self._last, 1e-9)
                left = f", {(trainer.max_steps - steps) / rate / 60:.1f} min left" if has_total and rate > 0 else ""
                pace = f"{rate:.1f} steps/s{left}"
            self._last, self._last_step = now, steps
            total = f"/{trainer.max_steps}" if has_total else ""
            metrics = " ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                               for k, v in self.get_metrics(trainer, pl_module).items() if k != "v_num")
            print(f"train step {steps}{total} ({pace}) {metrics}".rstrip(), file=sys.stderr, flush=True)

    return LineProgress
