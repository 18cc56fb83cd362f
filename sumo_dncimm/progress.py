"""Progress on long tasks: a bar with rate and time left on a terminal, plain
periodic lines when not (CI logs stay readable)."""
from __future__ import annotations

import sys
import time
from typing import Iterable, Iterator, TypeVar

from tqdm import tqdm

T = TypeVar("T")

LINE_INTERVAL = 10.0  # [s] between plain progress lines when stderr is not a terminal


def _fmt_time(seconds: float) -> str:
    seconds = max(0, int(seconds))
    return f"{seconds // 60}:{seconds % 60:02d}"


class Progress:
    """Counts work done; draws a tqdm bar on a terminal, else prints a line now and then."""

    def __init__(self, total: int | None, desc: str, unit: str = "it", stream=None,
                 interval: float = LINE_INTERVAL):
        self.total, self.desc, self.unit = total, desc, unit
        self.stream = stream or sys.stderr
        self.n = 0
        self.postfix = ""
        self._start = self._last = time.monotonic()
        self._interval = interval
        self._bar = None
        if getattr(self.stream, "isatty", lambda: False)():
            self._bar = tqdm(total=total, desc=desc, unit=unit, file=self.stream,
                             dynamic_ncols=True, leave=True)

    def update(self, n: int = 1) -> None:
        self.n += n
        if self._bar is not None:
            self._bar.update(n)
            return
        now = time.monotonic()
        if now - self._last >= self._interval:
            self._last = now
            self._line(now)

    def write(self, line: str, file=None) -> None:
        """A message line (to ``file``, default the bar's stream) that does not tear the bar."""
        if self._bar is not None:
            self._bar.write(line, file=file or self.stream)
        else:
            print(line, file=file or self.stream, flush=True)

    def set_postfix(self, text: str) -> None:
        self.postfix = text
        if self._bar is not None:
            self._bar.set_postfix_str(text)

    def _line(self, now: float) -> None:
        elapsed = now - self._start
        rate = self.n / elapsed if elapsed > 0 else 0.0
        if self.total:
            left = (self.total - self.n) / rate if rate > 0 else float("nan")
            head = f"{self.desc}: {self.n}/{self.total} {self.unit} ({100 * self.n / self.total:.0f}%)"
            tail = f", {rate:.1f} {self.unit}/s, {_fmt_time(elapsed)} elapsed, {_fmt_time(left) if left == left else '?'} left"
        else:
            head = f"{self.desc}: {self.n} {self.unit}"
            tail = f", {rate:.1f} {self.unit}/s, {_fmt_time(elapsed)} elapsed"
        extra = f" [{self.postfix}]" if self.postfix else ""
        print(head + tail + extra, file=self.stream, flush=True)

    def close(self, final_line: bool = True) -> None:
        if self._bar is not None:
            self._bar.close()
        elif final_line:
            self._line(time.monotonic())

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, exc_type, *exc) -> None:
        # On an error the error message stands alone: no closing progress line.
        self.close(final_line=exc_type is None)


def track(iterable: Iterable[T], total: int | None = None, desc: str = "", unit: str = "it") -> Iterator[T]:
    """Iterate with progress."""
    if total is None and hasattr(iterable, "__len__"):
        total = len(iterable)  # type: ignore[arg-type]
    with Progress(total, desc, unit) as bar:
        for item in iterable:
            yield item
            bar.update()


def say(message: str) -> None:
    """A status line for the user (stderr keeps stdout for results)."""
    print(message, file=sys.stderr, flush=True)
