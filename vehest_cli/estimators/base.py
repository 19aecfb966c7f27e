"""The one result type every estimator returns, and helpers they share."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class EstimateResult:
    """An estimator's trace and final value.

    ``trace_t`` [s], ``trace_value`` and ``trace_std`` [kg] at the reporting times;
    ``extras``: more columns of the trace (damping ...).  ``value``/``std`` are ``None``
    when the data cannot support an estimate (``insufficient_excitation``).
    """

    name: str
    quantity: str
    trace_t: np.ndarray
    trace_value: np.ndarray
    trace_std: np.ndarray
    value: float | None
    std: float | None
    converged: bool
    time_to_converge_s: float | None
    excitation: float
    insufficient_excitation: bool = False
    extras: dict[str, np.ndarray] = field(default_factory=dict)
    final_extras: dict[str, float] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    details: dict = field(default_factory=dict)  # estimator-specific summary fields (JSON-ready)
    series: dict = field(default_factory=dict)  # name -> (t, values): for the report only

    def summary(self) -> dict:
        out = {"quantity": self.quantity, "value_kg": _f(self.value), "std_kg": _f(self.std),
               "converged": bool(self.converged), "time_to_converge_s": _f(self.time_to_converge_s),
               "excitation": _f(self.excitation), "insufficient_excitation": bool(self.insufficient_excitation),
               "notes": list(self.notes)}
        out.update({k: _f(v) for k, v in self.final_extras.items()})
        out.update(_jsonable(self.details))
        return out


def _jsonable(x):
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (bool, str)) or x is None:
        return x
    if isinstance(x, (int, float, np.floating, np.integer)):
        return _f(x)
    return x


def _f(x):
    if x is None:
        return None
    x = float(x)
    return None if not np.isfinite(x) else x


def time_to_stay_within(t: np.ndarray, values: np.ndarray, final: float, band: float = 0.05) -> float | None:
    """First time after which the trace stays within ``band`` (relative) of ``final``."""
    if final is None or not np.isfinite(final) or values.size == 0:
        return None
    outside = ~(np.abs(values - final) <= band * abs(final))
    if not outside.any():
        return float(t[0])
    last = int(np.flatnonzero(outside)[-1])
    return float(t[last + 1]) if last + 1 < t.size else None


def converged_flag(t: np.ndarray, values: np.ndarray, window_s: float = 30.0, band: float = 0.02) -> bool:
    """Converged: over the last ``window_s`` the estimate moved less than ``band`` (relative)."""
    if values.size < 2 or not np.isfinite(values[-1]):
        return False
    last = t >= t[-1] - window_s
    if t[-1] - t[0] < window_s:
        return False
    seg = values[last]
    return bool(np.nanmax(seg) - np.nanmin(seg) <= band * abs(values[-1]))
