"""Stage-indexed parameters: a value per stage k = 0..N, given as one number or as an array."""

from __future__ import annotations

import numpy as np


def stagewise(value: object, N: int) -> np.ndarray:
    """``value`` as a float array of length ``N + 1`` (a scalar is the same at every stage)."""
    a = np.asarray(value, float)
    if a.ndim == 0:
        return np.full(N + 1, float(a))
    if a.shape != (N + 1,):
        raise ValueError(f"expected one value per stage k = 0..{N} (length {N + 1}), got shape {a.shape}")
    return a.copy()
