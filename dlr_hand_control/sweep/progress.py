"""A progress bar on stderr: done/total, failures, elapsed time and ETA.

On a terminal it redraws one line (``\\r``); otherwise (a log file, CI) it prints a line at
every 10 % so logs stay short.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO

BAR_WIDTH = 30


def _clock(seconds: float) -> str:
    seconds = max(round(seconds), 0)
    minutes, secs = divmod(seconds, 60)
    hours, minutes = divmod(minutes, 60)
    return f'{hours:d}:{minutes:02d}:{secs:02d}' if hours else f'{minutes:02d}:{secs:02d}'


class ProgressBar:
    """Counts finished tasks of a sweep and draws the bar.

    Args:
        total: Tasks in the sweep (including those already in a resumed file).
        done: Tasks already finished at the start (resume).
        stream: Where to draw (default stderr).
        enabled: False draws nothing.
    """

    def __init__(self, total: int, *, done: int = 0, stream: TextIO | None = None,
                 enabled: bool = True) -> None:
        self.total = total
        self.done = done
        self.failed = 0
        self._start_done = done
        self._stream = stream if stream is not None else sys.stderr
        self._enabled = enabled and total > 0
        self._tty = bool(getattr(self._stream, 'isatty', lambda: False)())
        self._started = time.monotonic()
        self._last_decile = -1
        self._drawn = False
        self.draw()

    def advance(self, *, failed: bool = False) -> None:
        """One more task finished."""
        self.done += 1
        self.failed += int(failed)
        self.draw()

    def line(self) -> str:
        """The bar as text."""
        fraction = self.done / self.total if self.total else 1.0
        filled = round(BAR_WIDTH * fraction)
        elapsed = time.monotonic() - self._started
        new = self.done - self._start_done
        remaining = self.total - self.done
        eta = _clock(elapsed / new * remaining) if new and remaining else '--:--'
        failed = f', {self.failed} failed' if self.failed else ''
        return (f'sweep [{"#" * filled}{"." * (BAR_WIDTH - filled)}] {self.done}/{self.total}'
                f'{failed}  {_clock(elapsed)} elapsed, ETA {eta}')

    def draw(self) -> None:
        """Redraw (terminal) or print a line at each new 10 % (log)."""
        if not self._enabled:
            return
        if self._tty:
            self._stream.write('\r' + self.line())
            self._drawn = True
        else:
            decile = 10 * self.done // self.total
            if decile == self._last_decile:
                return
            self._last_decile = decile
            self._stream.write(self.line() + '\n')
        self._stream.flush()

    def finish(self) -> None:
        """End the terminal line."""
        if self._enabled and self._tty and self._drawn:
            self._stream.write('\n')
            self._stream.flush()
            self._drawn = False
