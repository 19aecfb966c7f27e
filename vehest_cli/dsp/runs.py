"""Runs of a boolean mask: the one helper for "the stretches where the data are valid"."""

from __future__ import annotations

import numpy as np


def true_runs(mask) -> np.ndarray:
    """``[start, end)`` index pairs of the runs of ``True`` in ``mask``, shape ``(k, 2)``
    (``k = 0`` for a mask with no ``True``)."""
    edges = np.flatnonzero(np.diff(np.r_[False, np.asarray(mask, bool), False].astype(np.int8)))
    return edges.reshape(-1, 2)
