"""A sweep's progress on the terminal: runs done, failed, time left."""

from __future__ import annotations

import time

from .run import SweepProgress

__all__ = ["TerminalProgress"]

#: Least time between two redraws of the bar [s].
REDRAW_SECONDS = 0.2
#: Without a terminal, a line each time this fraction more is done.
LINE_STEP = 0.1


class TerminalProgress:
    """A one-line bar on a terminal; without one, a line every tenth.

    Call it with each :class:`~trajscale.sweeps.run.SweepProgress`;
    :meth:`say` prints a line of news above the bar.

    Args:
        stream: Where the bar goes (stderr).
        label: What is running (the sweep's name).
        out: Where news lines go (stdout), default ``stream``.
    """

    def __init__(self, stream, label: str, out=None) -> None:
        self.stream = stream
        self.out = out or stream
        self.label = label[:40]
        self.tty = hasattr(stream, "isatty") and stream.isatty()
        self.shown = False
        self._last = 0.0
        self._next_step = LINE_STEP

    def __call__(self, p: SweepProgress) -> None:
        now = time.monotonic()
        finished = p.done >= p.total
        if self.tty:
            if now - self._last < REDRAW_SECONDS and not finished:
                return
            self._last = now
            width = 24
            filled = int(width * p.done / max(1, p.total))
            self.stream.write(
                f"\r{self.label}  [{'#' * filled}{'.' * (width - filled)}] "
                f"{self.text(p)}\x1b[K"
            )
            self.stream.flush()
            self.shown = True
        elif p.done / max(1, p.total) >= self._next_step or finished:
            while p.done / max(1, p.total) >= self._next_step:
                self._next_step += LINE_STEP
            self.stream.write(f"{self.label}: {self.text(p)}\n")
            self.stream.flush()

    @staticmethod
    def text(p: SweepProgress) -> str:
        """``37/200 runs, 2 failed, 1:23 left``."""
        eta = p.eta
        left = "" if eta is None or p.done >= p.total else f", {_clock(eta)} left"
        return f"{p.done}/{p.total} runs, {p.failed} failed{left}"

    def say(self, line: str) -> None:
        """A line of news, above the bar."""
        self.clear()
        self.out.write(line + "\n")
        self.out.flush()

    def clear(self) -> None:
        """Take the bar off the terminal."""
        if self.shown:
            self.stream.write("\r\x1b[K")
            self.stream.flush()
            self.shown = False


def _clock(seconds: float) -> str:
    s = int(round(seconds))
    h, rest = divmod(s, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"
