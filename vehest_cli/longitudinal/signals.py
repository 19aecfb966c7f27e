"""Derived longitudinal signals (Randon et al., section 4.1; ALGORITHMS.md section 5).

Every signal passes the same causal 2nd-order low-pass (``lowpass_hz``, default 0.5 Hz; the
paper used 3 Hz then 0.3 Hz on 10 Hz CAN data).  Because ``m a(t) = f(t)`` is linear with a
constant ``m``, filtering ``a`` and ``f`` alike keeps the relation exact; what the filter
must not do is smear an invalid stretch (braking, a shift) into valid ones, which the
selection's margins take care of.

* **Wheel torque** ``T_w``: the ``wheel_torque`` channel, or
  ``engine_torque * i_g(gear) * i_f * eta`` with the configured ratios and efficiency (NaN in
  neutral, reverse or an unknown gear; ``eta`` divides instead of multiplying when the torque
  is negative, on overrun).  Heavy vehicles on J1939: the flywheel torque from the percent
  torques, ``(actual - friction) * reference`` plus the engine brake, the gearbox's reported
  ratio (ETC2) where it has one, and a driveline retarder after the gearbox
  (:func:`wheel_torque`).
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
from .grade import (FLAT_CORR_M, FLAT_GRADE_SD, IMU_OFFSET_SD, STRETCH_M, TRIP_M, GradeEstimate, distance_m,
                    fuse_imu_gnss, grade_from_altitude, joint_mass_grade)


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
    # heavy vehicles (J1939): used when the bus does not send EC1 / RC
    engine_reference_torque_nm: float | None = None
    retarder_reference_torque_nm: float | None = None
    engine_brake_reference_torque_nm: float | None = None
    nominal_total_mass_kg: float | None = None  # the joint mass-grade RLS starts from it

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
    grade_source: GradeEstimate | None = None  # where the grade came from and its error (grade.py)
    distance: np.ndarray | None = None  # m along the road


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


def driveline_ratio(cols: dict, pt: Powertrain) -> np.ndarray | None:
    """``i_g * i_f`` per sample: the gearbox's reported ratio (``gear_ratio``, J1939 ETC2) times
    the final drive where it is valid, else the configured ratio of the engaged ``gear``;
    ``None`` when neither source exists."""
    ratio = None
    if "gear" in cols:
        ratio = overall_ratio(np.asarray(cols["gear"], float), pt)
    if "gear_ratio" in cols and pt.final_drive is not None:
        gr = np.asarray(cols["gear_ratio"], float)
        reported = np.where(np.isfinite(gr) & (gr > 0.2), gr * pt.final_drive, np.nan)
        ratio = reported if ratio is None else np.where(np.isfinite(reported), reported, ratio)
    return ratio


def _reference(cols: dict, channel: str, configured: float | None, what: str) -> tuple[float, str]:
    """A reference torque: the median the bus sent (it is a constant, sent seldom), else the
    configured value."""
    if channel in cols:
        v = np.asarray(cols[channel], float)
        v = v[np.isfinite(v) & (v > 0)]
        if v.size:
            return float(np.median(v)), f"{channel} from the bus"
    if configured is not None:
        return float(configured), f"vehicle.{channel}_nm"
    raise MissingChannelError(f"longitudinal: {what} is a fraction of the {channel.replace('_', ' ')}, which the "
                              f"log does not carry: map {channel} (J1939 EC1 / RC) or set vehicle.{channel}_nm")


def flywheel_torque(cols: dict, pt: Powertrain) -> tuple[np.ndarray, list[str]] | None:
    """Net engine torque at the flywheel [N m] and how it was made, or ``None``.

    ``engine_torque`` when mapped; else, from J1939 (SAE J1939-71, EEC1/EEC3/EC1)::

        T_e = (engine_torque_fraction - friction_torque_fraction) * T_ref

    (the actual percent torque is *indicated* torque; without EEC3 the friction is taken as
    zero, which overstates the force, and a note says so), plus the engine brake,
    ``engine_brake_torque_fraction * T_ref,eb`` (negative when braking)."""
    how: list[str] = []
    if "engine_torque" in cols:
        te = np.asarray(cols["engine_torque"], float)
        how.append("engine_torque")
    elif "engine_torque_fraction" in cols:
        ref, src = _reference(cols, "engine_reference_torque", pt.engine_reference_torque_nm, "engine_torque_fraction")
        frac = np.asarray(cols["engine_torque_fraction"], float)
        if "friction_torque_fraction" in cols:
            fr = np.asarray(cols["friction_torque_fraction"], float)
            how.append(f"(engine_torque_fraction - friction_torque_fraction) x {ref:.0f} N m ({src})")
        else:
            fr = np.zeros_like(frac)
            how.append(f"engine_torque_fraction x {ref:.0f} N m ({src}); no friction_torque_fraction (J1939 EEC3): "
                       "friction taken as zero, the force and the mass come out high")
        te = (frac - fr) * ref
    else:
        return None
    if "engine_brake_torque_fraction" in cols:
        ref, src = _reference(cols, "engine_brake_reference_torque", pt.engine_brake_reference_torque_nm,
                              "engine_brake_torque_fraction")
        eb = np.asarray(cols["engine_brake_torque_fraction"], float)
        te = te + np.where(np.isfinite(eb), eb, 0.0) * ref
        how.append(f"+ engine brake x {ref:.0f} N m ({src})")
    return te, how


def _through(torque: np.ndarray, ratio: np.ndarray, eta: float) -> np.ndarray:
    """Torque through a gear of ``ratio`` with efficiency ``eta``: losses oppose the flow, so
    a driving torque arrives times ``eta`` and an overrun (braking) one divided by it."""
    return torque * ratio * np.where(torque >= 0, eta, 1.0 / eta)


def wheel_torque(cols: dict, pt: Powertrain) -> tuple[np.ndarray, str]:
    """``(T_w, how)``: the ``wheel_torque`` channel, or the flywheel torque through the gearbox
    and final drive (``i_g i_f``: the reported ratio or the configured gear's), plus a driveline
    retarder after the gearbox (``retarder_torque_fraction * T_ref,r * i_f``, negative)."""
    if "wheel_torque" in cols:
        return np.asarray(cols["wheel_torque"], float), "wheel_torque channel"
    engine = flywheel_torque(cols, pt)
    if engine is not None:
        ratio = driveline_ratio(cols, pt)
        if ratio is None or pt.final_drive is None or (not pt.gear_ratios and "gear_ratio" not in cols):
            raise MissingChannelError(
                "longitudinal: wheel torque from the engine needs the gearbox ratio: map gear (with "
                "vehicle.gear_ratios) or gear_ratio (J1939 ETC2), and set vehicle.final_drive (or map a "
                "wheel_torque channel)")
        te, how = engine
        tw = _through(te, ratio, pt.driveline_efficiency)
        how.append("x gear ratio x final drive x efficiency")
        if "retarder_torque_fraction" in cols:
            ref, src = _reference(cols, "retarder_reference_torque", pt.retarder_reference_torque_nm,
                                  "retarder_torque_fraction")
            rt = np.asarray(cols["retarder_torque_fraction"], float)
            tw = tw + _through(np.where(np.isfinite(rt), rt, 0.0) * ref, pt.final_drive, pt.driveline_efficiency)
            how.append(f"+ driveline retarder x {ref:.0f} N m ({src}) x final drive")
        return tw, " ".join(how)
    have = [c for c in ("engine_torque", "engine_torque_fraction", "gear", "gear_ratio") if c in cols]
    raise MissingChannelError(
        "longitudinal: needs wheel_torque, or engine_torque (or J1939 engine_torque_fraction) and gear or gear_ratio "
        f"(the trip has {', '.join(have) if have else 'none of them'}); map one in the config, e.g.\n"
        "  channels:\n    wheel_torque: {signal: MESSAGE.SIGNAL}")


GRADE_SOURCES = ("auto", "accel_x+altitude", "accel_x", "altitude", "joint", "joint_rls", "flat")


def derive(cols: dict, fs_hz: float, pt: Powertrain, lowpass_hz: float = 0.5, grade_lowpass_hz: float = 0.2,
           rate_hz: float = 10.0, assume_flat: bool = False, grade: str = "auto",
           pitch_per_accel: float = 0.0) -> LongSignals:
    """All derived signals, filtered at ``fs_hz`` and decimated to ``rate_hz``.

    The grade (``grade="auto"``): from ``accel_x`` (an IMU), else from GNSS ``altitude``
    (``grade.grade_from_altitude``), else zero when ``assume_flat``, else an unknown of each
    stretch of road estimated with the mass (``joint``: ``grade.within_stretches``, applied to
    the regression's components by the step; the grade signal is zero); ``joint_rls`` tracks
    it with the mass by Vahidi's RLS (``grade.joint_mass_grade``); ``grade`` names one source
    to use it alone.  ``pitch_per_accel`` [rad per m/s^2]: the body's pitch under acceleration,
    which an IMU fixed to the body reads as grade (``accel_x = a + g sin(alpha) + g theta``,
    ``theta = pitch_per_accel a``; ``VehicleConfig.pitch_per_accel``); taken out of the grade."""
    if "speed" not in cols:
        raise MissingChannelError("longitudinal: needs the vehicle speed; map it in the config, e.g.\n"
                                  "  channels:\n    speed: {signal: MESSAGE.SIGNAL, unit: km/h}")
    notes: list[str] = []
    torque, how = wheel_torque(cols, pt)
    notes.append(f"wheel torque from the {how}")
    v = lowpass(np.asarray(cols["speed"], float), fs_hz, lowpass_hz)
    acc = _derivative(v, fs_hz)
    tw = lowpass(torque, fs_hz, lowpass_hz)
    src = _grade(cols, fs_hz, v, acc, lowpass_hz, grade_lowpass_hz, assume_flat, grade, pitch_per_accel)
    alpha = src.alpha if src is not None else np.zeros_like(v)
    ratio = driveline_ratio(cols, pt)
    ratio = ratio / pt.wheel_radius_m if ratio is not None else np.full(v.shape, np.nan)
    factor = max(1, int(round(fs_hz / rate_hz)))
    pick = slice(None, None, factor)
    raw = {k: np.asarray(cols[k], float) for k in ("brake", "clutch", "gear", "yaw_rate", "steering_angle",
                                                   "accel_y", "engine_speed") if k in cols}
    raw = {k: _window_max(np.abs(x) if k in ("yaw_rate", "steering_angle", "accel_y") else x, factor)
           for k, x in raw.items()}
    sig = LongSignals(np.asarray(cols["t"], float)[pick], v[pick], acc[pick], alpha[pick], tw[pick], ratio[pick],
                      raw, fs_hz / factor, notes, src, distance_m(v, fs_hz)[pick])
    if src is None:  # Vahidi's RLS of mass and grade, on the decimated signals
        sig.grade_source = _joint(sig, pt)
        sig.grade = sig.grade_source.alpha
    sig.notes.append(sig.grade_source.note)
    return sig


def _joint(sig: LongSignals, pt: Powertrain) -> GradeEstimate:
    """The grade from :func:`grade.joint_mass_grade`, updated where the powertrain drives the
    vehicle (torque, no brake, no clutch or shift, above 5 m/s)."""
    r = pt.wheel_radius_m
    rot = pt.wheel_inertia_kgm2 / r ** 2 + pt.engine_inertia_kgm2 * np.nan_to_num(sig.ratio) ** 2
    force = sig.wheel_torque / r - 0.5 * pt.air_density * pt.cda_m2 * sig.speed ** 2 - rot * sig.accel
    valid = np.isfinite(force) & (sig.wheel_torque > 0) & (sig.speed > 5.0)
    for k in ("brake", "clutch"):
        if k in sig.raw:
            valid &= ~(sig.raw[k] > 0.5)
    _, _, est = joint_mass_grade(force, sig.accel, sig.speed, valid, sig.fs_hz, pt.nominal_total_mass_kg or 1500.0,
                                 pt.rolling_resistance)
    return est


def _grade(cols: dict, fs_hz: float, v: np.ndarray, acc: np.ndarray, lowpass_hz: float, grade_lowpass_hz: float,
           assume_flat: bool, which: str, pitch_per_accel: float = 0.0) -> GradeEstimate:
    """The first grade source the trip has (``which="auto"``), or the one named."""
    if which not in GRADE_SOURCES:
        raise ConfigError(f"longitudinal.grade: '{which}' is not one of {', '.join(GRADE_SOURCES)}")
    if which in ("auto", "accel_x", "accel_x+altitude") and "accel_x" in cols:
        ax = lowpass(np.asarray(cols["accel_x"], float), fs_hz, lowpass_hz)
        body = G0 * pitch_per_accel * acc  # the body's pitch under acceleration (small angle)
        alpha = lowpass(np.arcsin(np.clip((ax - acc - body) / G0, -0.5, 0.5)), fs_hz, grade_lowpass_hz)
        if which in ("auto", "accel_x+altitude") and "altitude" in cols:
            gnss = grade_from_altitude(np.asarray(cols["altitude"], float), v, fs_hz)
            return fuse_imu_gnss(alpha, gnss, distance_m(v, fs_hz))
        return GradeEstimate(alpha, "accel_x", IMU_OFFSET_SD, TRIP_M,
                             "grade from accel_x (IMU) minus the speed's derivative; its unknown offset "
                             f"({100 * IMU_OFFSET_SD:.1f} % of grade) is in the interval")
    if which in ("auto", "altitude") and "altitude" in cols:
        return grade_from_altitude(np.asarray(cols["altitude"], float), v, fs_hz)
    if which == "joint" or (which == "auto" and not assume_flat):
        return GradeEstimate(np.zeros_like(v), "joint", 0.0, STRETCH_M,
                             "no accel_x or altitude: the grade is an unknown of each "
                             f"{STRETCH_M:.0f} m of road, estimated with the mass (only the accelerations within "
                             "each stretch inform the mass)")
    if which == "joint_rls":
        return None  # estimated with the mass once the signals are decimated (derive)
    if which == "flat" or (which == "auto" and assume_flat):
        return GradeEstimate(np.zeros_like(v), "assumed flat", FLAT_GRADE_SD, FLAT_CORR_M,
                             "no accel_x or altitude: grade taken as zero (assume_flat); biased on hills, the interval "
                             f"allows {100 * FLAT_GRADE_SD:.1f} % of unknown grade per {FLAT_CORR_M:.0f} m")
    raise MissingChannelError(f"longitudinal: grade: {which} needs the {which} channel, which the trip lacks")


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
                          "cda_m2, rolling_resistance ...), or vehicle.preset: altima | bmw325 | light_truck | "
                          "tractor_semitrailer")
    keys = ("driveline_efficiency", "final_drive", "wheel_inertia_kgm2", "engine_inertia_kgm2", "cda_m2",
            "rolling_resistance", "rotating_mass_kg", "air_density", "engine_reference_torque_nm",
            "retarder_reference_torque_nm", "engine_brake_reference_torque_nm", "nominal_total_mass_kg")
    kw = {k: params[k] for k in keys if k in params and params[k] is not None}
    try:
        return Powertrain(float(params["wheel_radius_m"]), gear_ratios=tuple(float(g) for g in
                                                                              params.get("gear_ratios") or ()),
                          **{k: float(v) for k, v in kw.items()})
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"vehicle: powertrain values must be numbers ({exc})") from None
