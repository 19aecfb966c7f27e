"""Payload changes inside a trip (issue 16): the mass estimated again after every long stop, and
each segment tested against the one before.

A trip is cut at every stop of at least ``stop_s`` seconds (speed under ``STILL_MPS``: where
a trailer is coupled, or goods loaded); the regression runs on each segment's selected samples
alone (no memory across the cut).  Two consecutive segments' estimates ``m1, m2`` differ by

    z = (m2 - m1) / sqrt(n1^2 + c1^2 + n2^2 + c2^2)

where ``n`` is an estimate's noise term (the residuals' long-run variance) and ``c`` the part
of its model error that differs between segments of road (a GNSS grade's); errors common to
the whole trip (the force model's parameters, a calibration, an IMU's offset) are left out,
since they move both segments' masses alike and so cancel in a test of equality.  A change is reported as significant when
``|z| > z_change`` (3.0: 0.27 % false alarms per stop under the model).
"""

from __future__ import annotations

import numpy as np

from ..dsp.runs import true_runs

STILL_MPS = 0.5


def long_stops(t: np.ndarray, speed: np.ndarray, stop_s: float) -> list[tuple[float, float]]:
    """``(start, end)`` [s] of every standstill of at least ``stop_s`` seconds."""
    still = np.isfinite(speed) & (speed < STILL_MPS)
    out = []
    for a, b in true_runs(still):
        if t[b - 1] - t[a] >= stop_s:
            out.append((float(t[a]), float(t[b - 1])))
    return out


def segment_bounds(t: np.ndarray, stops: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """The driving between the trip's ends and its long stops."""
    edges = [float(t[0])] + [x for s in stops for x in s] + [float(t[-1])]
    return [(edges[i], edges[i + 1]) for i in range(0, len(edges), 2) if edges[i + 1] > edges[i]]


def compare(segments: list[dict], z_change: float = 3.0) -> list[dict]:
    """Each estimated segment's change against the previous estimated one, with its z."""
    prev = None
    for seg in segments:
        seg["change_kg"] = seg["change_z"] = None
        seg["payload_change"] = False
        if seg.get("value_kg") is None:
            continue
        if prev is not None:
            var = sum(s["noise_kg"] ** 2 + s["model_kg"] ** 2 for s in (prev, seg))
            d = seg["value_kg"] - prev["value_kg"]
            z = d / np.sqrt(var) if var > 0 else float("inf")
            seg.update(change_kg=float(d), change_z=float(z), payload_change=bool(abs(z) > z_change))
        prev = seg
    return segments
