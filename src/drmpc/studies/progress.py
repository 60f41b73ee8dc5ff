"""One progress line for long jobs (Monte Carlo seeds, comparison runs, closed-loop steps) on a text stream.

:class:`ProgressLine` draws ``  [#####-----] done/total extra`` redrawn in place (a terminal), or, with
``bar=False``, writes ``  [done/total] extra`` as a line of its own per update (a log that reads well in a
file or a CI job). The caller says what ``extra`` holds (units, times, counts), so every job's line keeps its
own words while the drawing is done once, here.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO


class ProgressLine:
    """A progress line on ``stream`` (``None``: ``sys.stderr`` at the time of writing); silent unless ``enabled``.

    ``update(done, total, extra_text)`` draws the state; with ``bar=True`` the line is redrawn in place and
    ended with a newline when ``done == total`` or on :meth:`close`. :meth:`elapsed` is the time since the
    line was made, for callers that show times or an estimate of the time left.
    """

    def __init__(self, enabled: bool, stream: TextIO | None = None, *, bar: bool = True, width: int = 30) -> None:
        self.enabled = bool(enabled)
        self.stream = stream
        self.bar = bar
        self.width = int(width)
        self.t0 = time.perf_counter()
        self._open = False  # a bar is drawn and its line not yet ended

    def _out(self) -> TextIO:
        return self.stream if self.stream is not None else sys.stderr

    def elapsed(self) -> float:
        """Seconds since the line was made."""
        return time.perf_counter() - self.t0

    def update(self, done: int, total: int, extra_text: str = "") -> None:
        """Show ``done`` of ``total`` with ``extra_text`` after the count."""
        if not self.enabled:
            return
        tail = f" {extra_text}" if extra_text else ""
        out = self._out()
        if self.bar:
            filled = int(done / max(total, 1) * self.width)
            out.write(f"\r  [{'#' * filled}{'-' * (self.width - filled)}] {done}/{total}{tail}")
            self._open = done != total
            if not self._open:
                out.write("\n")
        else:
            out.write(f"  [{done}/{total}]{tail}\n")
        out.flush()

    def close(self) -> None:
        """End a bar's line if it is still open (an interrupted job); nothing otherwise."""
        if self.enabled and self._open:
            self._out().write("\n")
            self._out().flush()
        self._open = False
