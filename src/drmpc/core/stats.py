"""Summary statistics of a series (solve times, message sizes, latencies): one definition for every report."""

from __future__ import annotations

import numpy as np

STAT_KEYS = ("median", "p95", "max", "mean")


def describe(values: object) -> dict[str, float] | None:
    """``{n, median, p95, max, mean}`` of the finite entries of ``values`` (plain floats), ``None`` if none."""
    x = np.asarray(values, float).ravel()
    x = x[np.isfinite(x)]
    if not x.size:
        return None
    return {
        "n": int(x.size),
        "median": float(np.median(x)),
        "p95": float(np.percentile(x, 95)),
        "max": float(np.max(x)),
        "mean": float(np.mean(x)),
    }


def stats_of(values: object, keys: tuple[str, ...] = STAT_KEYS) -> dict[str, float | None]:
    """The statistics ``keys`` of :func:`describe`, each ``None`` when there is no finite value."""
    d = describe(values)
    return {k: (d[k] if d else None) for k in keys}
