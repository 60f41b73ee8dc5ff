"""The progress monitor of route guidance (docs/formulation.md §9.1): a stall is a window of steps over which the
distance to go did not drop enough. :class:`drmpc.agents.route.Router` records the distance every step and acts on
a stall (side waypoint, or keeping its way with priority)."""

from __future__ import annotations

from collections import deque

import numpy as np


class ProgressMonitor:
    """Stall detection: over every ``window`` steps the distance to go must drop by ``min_progress``."""

    def __init__(self, window: int, min_progress: float) -> None:
        self.window = int(window)
        self.min_progress = float(min_progress)
        self.history: deque[float] = deque(maxlen=self.window + 1)

    def record(self, to_go: float) -> None:
        self.history.append(float(to_go))

    @property
    def progress(self) -> float:
        """The drop of the distance to go over the window (inf before a whole window is recorded)."""
        if len(self.history) <= self.window:
            return np.inf
        return self.history[0] - min(list(self.history)[1:])

    def stalled(self) -> bool:
        return self.progress < self.min_progress

    def reset(self) -> None:
        self.history.clear()
