"""Progress bars that suit where they are shown.

On a terminal: a tqdm bar, redrawn in place. Anywhere else (a log file, CI, a pipe): a
plain line at most every ``every_s`` seconds and one when done, so a log of a long run
stays readable instead of holding thousands of carriage-return redraws.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterable, Iterator
from typing import Any, TextIO

from tqdm import tqdm

LOG_EVERY_S = 10.0


class LineProgress:
    """The part of tqdm's interface this package uses (iterate, update, set_postfix, close), as log lines."""

    def __init__(
        self,
        iterable: Iterable | None = None,
        *,
        total: int | None,
        initial: int = 0,
        desc: str,
        unit: str,
        stream: TextIO,
        every_s: float = LOG_EVERY_S,
        clock: Callable[[], float] = time.monotonic,
    ):
        self.iterable, self.total, self.n, self.desc, self.unit = iterable, total, initial, desc, unit
        self.stream, self.every_s, self.clock = stream, every_s, clock
        self.start = self.last = clock()
        self.initial, self.postfix, self.closed = initial, "", False

    def __iter__(self) -> Iterator:
        for item in self.iterable or ():
            yield item
            self.update(1)
        self.close()

    def update(self, n: int = 1) -> None:
        self.n += n
        if self.clock() - self.last >= self.every_s:
            self._line()

    def set_postfix(self, refresh: bool = False, **values: Any) -> None:
        self.postfix = ", ".join(f"{k}={v}" for k, v in values.items())

    def close(self) -> None:
        """The last line: '(done)' when the total was reached, '(stopped)' when not; none if nothing ran."""
        if not self.closed:
            self.closed = True
            if self.n > self.initial or (self.total is not None and self.n >= self.total):
                self._line(done=True)

    def _line(self, done: bool = False) -> None:
        now = self.clock()
        self.last = now
        elapsed = now - self.start
        rate = (self.n - self.initial) / elapsed if elapsed > 0 else 0.0
        count = f"{self.n}/{self.total}" if self.total is not None else f"{self.n}"
        parts = [f"{self.desc}: {count} {self.unit}s", f"{elapsed:.0f} s"]
        if rate > 0:
            parts.append(f"{rate:.3g} {self.unit}/s")
            if not done and self.total is not None:
                parts.append(f"about {(self.total - self.n) / rate:.0f} s left")
        if self.postfix:
            parts.append(self.postfix)
        end = "" if not done else (" (done)" if self.total is None or self.n >= self.total else " (stopped)")
        print(", ".join(parts) + end, file=self.stream, flush=True)


def progress_bar(
    iterable: Iterable | None = None,
    *,
    total: int | None = None,
    initial: int = 0,
    desc: str,
    unit: str,
    enabled: bool = True,
    leave: bool = True,
    stream: TextIO | None = None,
):
    """A tqdm bar on a terminal, :class:`LineProgress` elsewhere, nothing when not ``enabled``."""
    stream = stream if stream is not None else sys.stderr
    if total is None and iterable is not None and hasattr(iterable, "__len__"):
        total = len(iterable)  # type: ignore[arg-type]
    if not enabled:
        return tqdm(iterable, total=total, initial=initial, disable=True)
    if stream.isatty():
        return tqdm(iterable, total=total, initial=initial, desc=desc, unit=unit, leave=leave, file=stream,
                    dynamic_ncols=True, smoothing=0.05)
    return LineProgress(iterable, total=total, initial=initial, desc=desc, unit=unit, stream=stream)
