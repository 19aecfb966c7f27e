"""The one result type every estimator returns, the trace recorder they share, and helpers."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..flags import Flag
from ..models.base_excitation import DEFAULT_PRIOR, Prior  # noqa: F401 - the estimators' prior


@dataclass(kw_only=True)
class EstimateResult:
    """An estimator's trace and final value (built by keyword only).

    ``trace_t`` [s], ``trace_value`` and ``trace_std`` [kg] at the reporting times;
    ``extras``: more columns of the trace (damping ...).  ``value``/``std`` are ``None``
    when the data cannot support an estimate (``insufficient_excitation``).  ``flags``: the
    :class:`~vehest_cli.flags.Flag` names that apply, in the order they were raised (the note
    that explains each one is in ``notes``).
    """

    name: str
    quantity: str
    trace_t: np.ndarray
    trace_value: np.ndarray
    trace_std: np.ndarray
    value: float | None = None
    std: float | None = None
    converged: bool = False
    time_to_converge_s: float | None = None
    excitation: float = 0.0
    insufficient_excitation: bool = False
    flags: list[Flag] = field(default_factory=list)
    extras: dict[str, np.ndarray] = field(default_factory=dict)
    final_extras: dict[str, float] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    details: dict = field(default_factory=dict)  # estimator-specific summary fields (JSON-ready)
    series: dict = field(default_factory=dict)  # name -> (t, values): for the report only

    def flag(self, flag: Flag, note: str | None = None) -> None:
        """Raise ``flag`` (once), with the note that explains it."""
        if flag not in self.flags:
            self.flags.append(Flag(flag))
        if note:
            self.notes.append(note)

    def summary(self) -> dict:
        out = {"quantity": self.quantity, "value_kg": _f(self.value), "std_kg": _f(self.std),
               "converged": bool(self.converged), "time_to_converge_s": _f(self.time_to_converge_s),
               "excitation": _f(self.excitation), "insufficient_excitation": bool(self.insufficient_excitation),
               "flags": [f.value for f in self.flags], "notes": list(self.notes)}
        out.update({k: _f(v) for k, v in self.final_extras.items()})
        out.update(_jsonable(self.details))
        return out


class TraceRecorder:
    """The trace every estimator reports: one point every ``report_s`` seconds of samples.

    Sample ``k`` (0-based) closes a reporting block when ``(k + 1) % block == 0`` with
    ``block = round(report_s * fs_hz)`` (at least 1); :meth:`ends` gives those indices at
    once for the vectorised estimators, ``partial=True`` adding the last sample when the
    data end inside a block.  :meth:`add` records a point; :meth:`arrays` returns them.
    """

    def __init__(self, fs_hz: float, report_s: float):
        self.block = max(1, int(round(report_s * fs_hz)))
        self.t: list[float] = []
        self.value: list[float] = []
        self.std: list[float] = []
        self.extras: dict[str, list[float]] = {}

    def due(self, k: int) -> bool:
        return (k + 1) % self.block == 0

    def ends(self, n: int, partial: bool = False) -> np.ndarray:
        idx = np.arange(self.block - 1, n, self.block)
        if partial and n % self.block:
            idx = np.r_[idx, n - 1]
        return idx

    def add(self, t: float, value: float, std: float, **extras: float) -> None:
        self.t.append(t)
        self.value.append(value)
        self.std.append(std)
        for k, v in extras.items():
            self.extras.setdefault(k, []).append(v)

    def __len__(self) -> int:
        return len(self.t)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        return (np.array(self.t), np.array(self.value), np.array(self.std),
                {k: np.array(v) for k, v in self.extras.items()})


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


JACKKNIFE_BLOCKS = 20  # final stds of the sum-based estimators: a delete-a-block jackknife over this many blocks


def jackknife_std(leave_one_out: np.ndarray) -> float:
    """Delete-a-group jackknife std from the ``B`` estimates with one block left out each
    (Künsch 1989): ``sqrt((B - 1) / B sum_b (x_(-b) - mean x_(-b))^2)``."""
    x = np.asarray(leave_one_out, float)
    if x.size < 2 or not np.isfinite(x).all():
        return float("nan")
    return float(np.sqrt((x.size - 1) / x.size * np.sum((x - x.mean()) ** 2)))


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
    """Converged: over the last quarter of the trace, and at least the last ``window_s``, the
    estimate moved less than ``band`` (relative).  A trace that creeps steadily (1 % a minute)
    passes a 30 s window but not a quarter of a 10-minute trip: that is drift, not convergence."""
    if values.size < 2 or not np.isfinite(values[-1]):
        return False
    if t[-1] - t[0] < window_s:
        return False
    span = max(window_s, 0.25 * (t[-1] - t[0]))
    seg = values[t >= t[-1] - span]
    return bool(np.nanmax(seg) - np.nanmin(seg) <= band * abs(values[-1]))


def sprung_result(name: str, trace: TraceRecorder, excitation: float, min_excitation: float,
                  max_rel_std: float, notes: list[str]) -> EstimateResult:
    """A grid or PC-ML sprung-mass result from its trace: the last point is the estimate,
    withheld (``insufficient_excitation``) when the input rms is below ``min_excitation`` or
    the relative std above ``max_rel_std``."""
    t, m, sd, extras = trace.arrays()
    if m.size == 0:
        res = EstimateResult(name=name, quantity="sprung_mass", trace_t=t, trace_value=m, trace_std=sd,
                             excitation=excitation, insufficient_excitation=True, notes=list(notes))
        res.flag(Flag.INSUFFICIENT_EXCITATION, "insufficient excitation: no usable data")
        return res
    c = extras.get("damping", np.empty(0))
    value, std = float(m[-1]), float(sd[-1])
    poor = excitation < min_excitation or not np.isfinite(std) or std > max_rel_std * abs(value)
    res = EstimateResult(
        name=name, quantity="sprung_mass", trace_t=t, trace_value=m, trace_std=sd,
        value=None if poor else value, std=None if poor else std,
        converged=(not poor) and converged_flag(t, m),
        time_to_converge_s=None if poor else time_to_stay_within(t, m, value),
        excitation=excitation, insufficient_excitation=poor, extras={"damping": c},
        final_extras={"damping_nspm": float(c[-1])} if c.size else {}, notes=list(notes))
    if poor:
        res.flag(Flag.INSUFFICIENT_EXCITATION, f"insufficient excitation (input rms {excitation:.3f} m/s^2, "
                 f"relative std {std / abs(value) if value else float('inf'):.2f}): no estimate")
    return res
