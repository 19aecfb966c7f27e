"""Derived longitudinal signals (Randon et al., section 4.1; ALGORITHMS.md section 5).

Every signal passes the same causal 2nd-order low-pass (``lowpass_hz``, default 0.5 Hz; the
paper used 3 Hz then 0.3 Hz on 10 Hz CAN data).  Because ``m a(t) = f(t)`` is linear with a
constant ``m``, filtering ``a`` and ``f`` alike keeps the relation exact; what the filter
must not do is smear an invalid stretch (braking, a shift) into valid ones, which the
selection's margins take care of.

* **Wheel torque** ``T_w``: the ``wheel_torque`` channel, or
  ``engine_torque * i_g(gear) * i_f * eta`` with the configured ratios and efficiency (NaN in
  neutral, reverse or an unknown gear).
* **Acceleration** ``x'' = d/dt LP(speed)`` (central differences of the filtered speed).
* **Grade**: an accelerometer along the body axis feels ``x'' + g sin(alpha)``, so
  ``alpha = asin((LP(accel_x) - x'') / g)``, low-passed once more (``grade_lowpass_hz``,
  default 0.2 Hz) to keep it "stabilised".  It also feels the body's pitch from load
  transfer, which the selection's acceleration limit keeps small.  Without ``accel_x`` the
  grade is unknown; ``assume_flat: true`` takes it as zero (biased on hills, and said so).
* **Overall ratio** ``R = i_g(gear) i_f / r`` [1/m] for the engine's rotating inertia,
  ``J_e R^2`` being its equivalent mass.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..channels import G0
from ..dsp.filters import lowpass
from ..dsp.runs import true_runs
from ..errors import ConfigError, MissingChannelError


@dataclass(frozen=True)
class Powertrain:
    """What the force model knows of the vehicle (spec-sheet values, ``vehicle:`` config)."""

    wheel_radius_m: float
    driveline_efficiency: float = 0.92
    gear_ratios: tuple[float, ...] = ()
    final_drive: float | None = None
    wheel_inertia_kgm2: float = 4.4  # all four wheels
    engine_inertia_kgm2: float = 0.18
    cda_m2: float = 0.68
    rolling_resistance: float = 0.011
    rotating_mass_kg: float | None = None  # used when the gear is unknown
    air_density: float = 1.2

    def fingerprint(self) -> dict:
        """The values a calibrated model depends on (compared when it is loaded)."""
        return {"wheel_radius_m": self.wheel_radius_m, "gear_ratios": list(self.gear_ratios),
                "final_drive": self.final_drive, "driveline_efficiency": self.driveline_efficiency}


@dataclass
class LongSignals:
    """Derived signals on the estimation grid (all arrays the same length)."""

    t: np.ndarray
    speed: np.ndarray  # m/s, filtered
    accel: np.ndarray  # x'' [m/s^2]
    grade: np.ndarray  # alpha [rad]
    wheel_torque: np.ndarray  # N m
    ratio: np.ndarray  # overall ratio / wheel radius [1/m]; NaN when unknown
    raw: dict  # unfiltered discrete channels for the selection (brake, clutch, gear, yaw ...)
    fs_hz: float
    notes: list[str]


def overall_ratio(gear: np.ndarray, pt: Powertrain) -> np.ndarray:
    """``i_g(gear) * i_f`` per sample; NaN in neutral, reverse or beyond the configured gears."""
    out = np.full(np.shape(gear), np.nan)
    if not pt.gear_ratios or pt.final_drive is None:
        return out
    g = np.asarray(gear, float)
    ok = np.isfinite(g) & (g >= 1) & (g <= len(pt.gear_ratios)) & (np.round(g) == g)
    ratios = np.asarray(pt.gear_ratios, float)
    out[ok] = ratios[g[ok].astype(int) - 1] * pt.final_drive
    return out


def wheel_torque(cols: dict, pt: Powertrain) -> tuple[np.ndarray, str]:
    """``(T_w, how)``: the channel, or the engine torque through the gearbox."""
    if "wheel_torque" in cols:
        return np.asarray(cols["wheel_torque"], float), "wheel_torque channel"
    if "engine_torque" in cols and "gear" in cols:
        if not pt.gear_ratios or pt.final_drive is None:
            raise MissingChannelError(
                "longitudinal: wheel torque from engine_torque needs vehicle.gear_ratios and vehicle.final_drive "
                "in the config (or map a wheel_torque channel)")
        ratio = overall_ratio(np.asarray(cols["gear"], float), pt)
        return (np.asarray(cols["engine_torque"], float) * ratio * pt.driveline_efficiency,
                "engine_torque x gear ratio x final drive x efficiency")
    have = [c for c in ("engine_torque", "gear") if c in cols]
    raise MissingChannelError(
        "longitudinal: needs wheel_torque, or engine_torque and gear (the trip has "
        f"{', '.join(have) if have else 'neither'}); map one in the config, e.g.\n"
        "  channels:\n    wheel_torque: {signal: MESSAGE.SIGNAL}")


def derive(cols: dict, fs_hz: float, pt: Powertrain, lowpass_hz: float = 0.5, grade_lowpass_hz: float = 0.2,
           rate_hz: float = 10.0, assume_flat: bool = False) -> LongSignals:
    """All derived signals, filtered at ``fs_hz`` and decimated to ``rate_hz``."""
    if "speed" not in cols:
        raise MissingChannelError("longitudinal: needs the vehicle speed; map it in the config, e.g.\n"
                                  "  channels:\n    speed: {signal: MESSAGE.SIGNAL, unit: km/h}")
    notes: list[str] = []
    torque, how = wheel_torque(cols, pt)
    notes.append(f"wheel torque from the {how}")
    v = lowpass(np.asarray(cols["speed"], float), fs_hz, lowpass_hz)
    acc = _derivative(v, fs_hz)
    tw = lowpass(torque, fs_hz, lowpass_hz)
    if "accel_x" in cols:
        ax = lowpass(np.asarray(cols["accel_x"], float), fs_hz, lowpass_hz)
        alpha = np.arcsin(np.clip((ax - acc) / G0, -0.5, 0.5))
        alpha = lowpass(alpha, fs_hz, grade_lowpass_hz)
    elif assume_flat:
        alpha = np.zeros_like(v)
        notes.append("no accel_x: grade taken as zero (longitudinal.assume_flat); biased on hills")
    else:
        raise MissingChannelError(
            "longitudinal: the road grade needs accel_x (the IMU's longitudinal acceleration); map it, or set "
            "assume_flat: true in the longitudinal step for flat routes")
    ratio = overall_ratio(np.asarray(cols["gear"], float), pt) / pt.wheel_radius_m if "gear" in cols \
        else np.full(v.shape, np.nan)
    factor = max(1, int(round(fs_hz / rate_hz)))
    pick = slice(None, None, factor)
    raw = {k: np.asarray(cols[k], float) for k in ("brake", "clutch", "gear", "yaw_rate", "steering_angle",
                                                   "accel_y", "engine_speed") if k in cols}
    raw = {k: _window_max(np.abs(x) if k in ("yaw_rate", "steering_angle", "accel_y") else x, factor)
           for k, x in raw.items()}
    return LongSignals(np.asarray(cols["t"], float)[pick], v[pick], acc[pick], alpha[pick], tw[pick], ratio[pick],
                       raw, fs_hz / factor, notes)


def _derivative(x: np.ndarray, fs_hz: float) -> np.ndarray:
    """Central differences within each NaN-free run."""
    out = np.full(x.shape, np.nan)
    ok = np.isfinite(x)
    for a, b in true_runs(ok):
        if b - a >= 2:
            out[a:b] = np.gradient(x[a:b], 1.0 / fs_hz)
    return out


def _window_max(x: np.ndarray, factor: int) -> np.ndarray:
    """Decimate a discrete or magnitude channel keeping each window's maximum (a brake tap
    between two kept samples still counts); NaN if the whole window is NaN."""
    if factor <= 1:
        return x
    n = -(-x.size // factor) * factor
    pad = np.full(n, np.nan)
    pad[:x.size] = x
    w = pad.reshape(-1, factor)
    with np.errstate(all="ignore"):
        out = np.nanmax(np.where(np.isnan(w), -np.inf, w), axis=1)
    out[np.isneginf(out)] = np.nan
    return out


def powertrain(params: dict) -> Powertrain:
    """The force model's vehicle values from the merged ``vehicle:`` parameters."""
    if "wheel_radius_m" not in params:
        raise ConfigError("vehicle: longitudinal estimation needs wheel_radius_m (and gear_ratios, final_drive, "
                          "cda_m2, rolling_resistance ...), or vehicle.preset: altima | bmw325 | light_truck")
    keys = ("driveline_efficiency", "final_drive", "wheel_inertia_kgm2", "engine_inertia_kgm2", "cda_m2",
            "rolling_resistance", "rotating_mass_kg", "air_density")
    kw = {k: params[k] for k in keys if k in params and params[k] is not None}
    try:
        return Powertrain(float(params["wheel_radius_m"]), gear_ratios=tuple(float(g) for g in
                                                                              params.get("gear_ratios") or ()),
                          **{k: float(v) for k, v in kw.items()})
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"vehicle: powertrain values must be numbers ({exc})") from None
