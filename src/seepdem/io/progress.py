"""A one-line progress report for long runs (``seepdem run``), kept out of the step loop.

``Progress.update(done, figures)`` is called once per chunk of steps. It draws a bar, the
percentage, the ETA and a few live figures (``{"t": "0.012 s", ...}``) on ``stream`` (stderr by
default): on a terminal it redraws one line with a carriage return at most every
``tty_interval`` seconds; otherwise (a log file, a pipe) it writes one full line every
``interval`` seconds. ``due()`` says whether the next update would print, so the caller
computes its figures only then. ``close()`` ends the line with the final state.
"""
from __future__ import annotations

import sys
import time

__all__ = ["Progress", "format_duration"]


def format_duration(sec: float) -> str:
    """A short human duration: 42 s, 3.5 min, 2.1 h."""
    if sec != sec or sec == float("inf"):
        return "?"
    if sec < 120:
        return f"{sec:.0f} s" if sec >= 10 else f"{sec:.1f} s"
    if sec < 7200:
        return f"{sec / 60:.1f} min"
    return f"{sec / 3600:.1f} h"


class Progress:
    """Progress of a run of ``total`` steps (``exact=False``: at most ``total``, e.g. until
    equilibrium; the ETA is then an upper bound).

    Args:
        total: steps planned.
        exact: whether the run will take all ``total`` steps.
        stream: where to write (default ``sys.stderr``).
        interval: seconds between lines when ``stream`` is not a terminal.
        tty_interval: seconds between redraws on a terminal.
        width: bar width in characters.
        clock: a monotonic clock [s] (for tests).
    """

    def __init__(self, total: int, *, exact: bool = True, stream=None, interval: float = 10.0,
                 tty_interval: float = 0.25, width: int = 20, clock=time.monotonic):
        self.total, self.exact = max(int(total), 1), bool(exact)
        self.stream = stream if stream is not None else sys.stderr
        try:
            self.tty = bool(self.stream.isatty())
        except (AttributeError, ValueError):
            self.tty = False
        self.interval = float(tty_interval if self.tty else interval)
        self.width, self.clock = int(width), clock
        self.t0 = clock()
        self._last = None                       # time of the last line (None: nothing printed yet)
        self._len = 0
        self.lines = 0

    def due(self) -> bool:
        """Whether ``update`` would print now."""
        return self._last is None or self.clock() - self._last >= self.interval

    def line(self, done: int, figures: dict | None = None, finished: bool | str = False) -> str:
        """The text of the progress line after ``done`` steps (``finished``: the run is over,
        e.g. at equilibrium before ``total``; a string says how, e.g. "interrupted")."""
        frac = min(max(done / self.total, 0.0), 1.0)
        fill = int(round(frac * self.width))
        elapsed = self.clock() - self.t0
        rate = done / elapsed if elapsed > 0 else 0.0
        if isinstance(finished, str):
            eta = finished
        elif finished or done >= self.total:
            eta = "done"
        elif rate > 0:
            eta = ("ETA " if self.exact else "ETA <= ") + format_duration((self.total - done) / rate)
        else:
            eta = "ETA ?"
        of = f"{done}/{self.total}" if self.exact else f"{done} (at most {self.total})"
        parts = [f"[{'#' * fill}{'-' * (self.width - fill)}] {100 * frac:3.0f}%", f"step {of}", eta,
                 f"{rate:.3g} steps/s"]
        parts += [f"{k} {v}" for k, v in (figures or {}).items()]
        return "  ".join(parts)

    def update(self, done: int, figures: dict | None = None, force: bool = False,
               finished: bool | str = False) -> bool:
        """Print the line if it is due (or ``force``); returns whether it printed."""
        if not (force or self.due()):
            return False
        text = self.line(done, figures, finished)
        if self.tty:
            pad = max(0, self._len - len(text))
            self.stream.write("\r" + text + " " * pad)
            self._len = len(text)
        else:
            self.stream.write(text + "\n")
        self.stream.flush()
        self._last = self.clock()
        self.lines += 1
        return True

    def close(self, done: int, figures: dict | None = None, status: str = "done") -> None:
        """Print the final line (and end it on a terminal); ``status`` replaces the ETA."""
        self.update(done, figures, force=True, finished=status)
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()
