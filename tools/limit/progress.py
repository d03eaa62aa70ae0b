"""Progress of the long searches on stderr: stage lines, time-left estimates, bars.

A `Progress` wraps the line writer the command passes (or None: silent). Stages of
many equal items (cycles run, simulated steps) go through `track`: a tqdm bar when
`bars` (stderr is a terminal), else a line at most every `every_s` seconds with the
count done and the estimated time left, so the terminal is never silent for long.
Nothing here changes what is computed.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterable, Iterator
from typing import TypeVar

T = TypeVar("T")

__all__ = ["Progress", "time_left"]


def time_left(elapsed_s: float, done: float, total: float) -> str:
    """ "about N s left" for `done` of `total` equal items after `elapsed_s` seconds."""
    if done <= 0:
        return "time left unknown"
    left = max(0.0, elapsed_s / done * (total - done))
    if left >= 90:
        return f"about {left / 60:.1f} min left"
    return f"about {left:.0f} s left"


class Progress:
    """Stage lines (`progress(msg)`) and per-item tracking (`progress.track(...)`)."""

    def __init__(
        self,
        write: Callable[[str], None] | None = None,
        *,
        bars: bool = False,
        every_s: float = 10.0,
        clock: Callable[[], float] = time.perf_counter,
    ):
        self.write = write
        self.bars = bars
        self.every_s = every_s
        self.clock = clock

    @classmethod
    def of(cls, log: Progress | Callable[[str], None] | None) -> Progress:
        """`log` itself if it is a Progress, else a Progress writing lines with it."""
        return log if isinstance(log, Progress) else cls(log)

    def __call__(self, msg: str) -> None:
        if self.write is not None:
            self.write(msg)

    def track(self, items: Iterable[T], total: int, desc: str) -> Iterator[T]:
        """Yields `items`, showing how many of `total` are done and the time left."""
        if self.write is None or total <= 0:
            yield from items
        elif self.bars:
            from tqdm import tqdm

            with tqdm(items, total=total, desc="  " + desc, leave=False, file=sys.stderr) as bar:
                yield from bar
        else:
            yield from self._lines(items, total, desc)

    def _lines(self, items: Iterable[T], total: int, desc: str) -> Iterator[T]:
        t0 = last = self.clock()
        for done, item in enumerate(items, 1):
            yield item
            now = self.clock()
            if now - last >= self.every_s and done < total:
                last = now
                self(
                    f"    {desc}: {done}/{total} in {now - t0:.0f} s, "
                    f"{time_left(now - t0, done, total)}"
                )
