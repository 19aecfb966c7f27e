"""``longitudinal``: total mass from longitudinal dynamics (Randon et al.): derived signals ->
validity selection -> force model -> RLS with forgetting and a self-aware interval
(``longitudinal/``, ``longitudinal/estimator.py``).

    - longitudinal:
        model: physical            # or the folder written by `vehest calibrate-longitudinal`
        hybrid: true               # with a calibrated folder: also `longitudinal_hybrid`
        lowpass_hz: 0.5            # every signal, before selection (Randon: 3 Hz then 0.3 Hz)
        grade_lowpass_hz: 0.2
        rate_hz: 10                # estimation rate (the paper's CAN rate)
        memory_s: 600              # RLS forgetting: memory in seconds of selected driving (null: none)
        assume_flat: false         # no accel_x: take the grade as zero
        selection: {min_speed_mps: 5, max_accel_mps2: 1.5, max_yaw_rate_radps: 0.04, ...}
        uncertainty: {torque_gain: 0.05, rotating_mass: 0.2, cda: 0.1, rolling_resistance: 0.2}
        min_selected_s: 60         # less selected driving: no number, and the summary says why
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import AliasChoices, BaseModel, ConfigDict, Field

from ..artifacts import ArtifactError
from ..channels import G0
from ..errors import MissingChannelError
from ..flags import Flag
from ..longitudinal.artifact import load_model
from ..longitudinal.estimator import LongitudinalEstimator
from ..longitudinal.force_model import Uncertainty, components, physical_model
from ..longitudinal.grade import TRIP_M, grade_mass_rel_sd, within_stretches
from ..longitudinal.segments import compare, long_stops, segment_bounds
from ..longitudinal.selection import SelectionRules, select
from ..longitudinal.signals import derive, powertrain
from .base import Estimate, Step, StepOptions, StepResult, StepUnavailable


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", populate_by_name=True)


class SelectionOptions(_Strict):
    """The validity rules (``longitudinal/selection.py``, whose ``SelectionRules`` holds the
    defaults and their units); null switches a rule off."""

    min_speed_mps: float | None = SelectionRules.min_speed_mps
    max_speed_mps: float | None = SelectionRules.max_speed_mps
    max_accel_mps2: float | None = SelectionRules.max_accel_mps2
    max_yaw_rate_radps: float | None = Field(SelectionRules.max_yaw_rate_radps,
                                             validation_alias=AliasChoices("max_yaw_rate_radps", "max_yaw_rate"))
    max_steering_rad: float | None = SelectionRules.max_steering_rad
    max_grade_rad: float | None = SelectionRules.max_grade_rad
    max_grade_rate_radps: float | None = Field(SelectionRules.max_grade_rate_radps, validation_alias=AliasChoices(
        "max_grade_rate_radps", "max_grade_rate"))
    min_wheel_torque_nm: float | None = SelectionRules.min_wheel_torque_nm
    decel_without_brake_mps2: float = Field(SelectionRules.decel_without_brake_mps2, validation_alias=AliasChoices(
        "decel_without_brake_mps2", "decel_without_brake"))
    margin_s: float = Field(SelectionRules.margin_s, ge=0)


class UncertaintyOptions(_Strict):
    """Spreads of the physical force model's parameters, 1 sigma (``force_model.Uncertainty``
    holds the defaults): relative, ``constant_n`` in N."""

    torque_gain: float = Field(Uncertainty.torque_gain, ge=0)
    rotating_mass: float = Field(Uncertainty.rotating_mass, ge=0)
    cda: float = Field(Uncertainty.cda, ge=0)
    rolling_resistance: float = Field(Uncertainty.rolling_resistance, ge=0)
    constant_n: float = Field(Uncertainty.constant_n, ge=0)


LONGITUDINAL_CHANNELS = ("speed",)  # and a grade source: accel_x or altitude (derive says which is missing)


class LongitudinalOptions(StepOptions):
    model: str = Field("physical", description="'physical', or a model folder from calibrate-longitudinal "
                       "(relative to the config file; resolved at load)")
    hybrid: bool = True
    lowpass_hz: float = Field(0.5, gt=0)
    grade_lowpass_hz: float = Field(0.2, gt=0)
    rate_hz: float = Field(10.0, gt=0, le=1000)
    memory_s: float | None = Field(LongitudinalEstimator.memory_s, gt=0)
    assume_flat: bool = False
    grade: Literal["auto", "accel_x+altitude", "accel_x", "altitude", "joint", "joint_rls", "flat"] = Field(
        "auto", description="grade source: auto = accel_x (IMU) with its offset measured against altitude (GNSS) "
        "when both exist, else accel_x, else altitude, else flat if assume_flat, else joint (an unknown of each "
        "200 m of road, estimated with the mass); joint_rls: Vahidi et al.'s two-forgetting RLS (the published "
        "method, weaker)")
    segment_stop_s: float | None = Field(90.0, gt=0, description="estimate the mass again after every stop this "
                                         "long (loading, coupling a trailer); null: one mass per trip")
    z_change: float = Field(3.0, gt=0, description="a segment's change against the previous one is a payload "
                            "change above this z")
    estimate_offset: bool = Field(True, description="estimate a constant force with the mass (the rolling "
                                  "resistance's, a constant drag's and an accelerometer offset's error, under their "
                                  "configured spreads); false: the paper's fixed force model")
    pitch_correction: bool = Field(True, description="take the body's pitch under acceleration out of accel_x's "
                                   "grade (from vehicle.cg_height_m and the wheel rates; the physical model only: a "
                                   "calibrated one learns it with the rotating mass)")
    selection: SelectionOptions = SelectionOptions()
    uncertainty: UncertaintyOptions = UncertaintyOptions()
    min_selected_s: float = Field(LongitudinalEstimator.min_selected_s, ge=0)
    max_relative_std: float = Field(LongitudinalEstimator.max_relative_std, gt=0)
    max_residual_ratio: float = Field(LongitudinalEstimator.max_residual_ratio, gt=0)
    hac_lag_s: float = Field(LongitudinalEstimator.hac_lag_s, ge=0)
    report_s: float = Field(LongitudinalEstimator.report_s, gt=0)

    def signal_settings(self) -> dict:
        """What a calibrated model must have been trained with."""
        return {"lowpass_hz": self.lowpass_hz, "grade_lowpass_hz": self.grade_lowpass_hz, "rate_hz": self.rate_hz}

    def rules(self) -> SelectionRules:
        return SelectionRules(**self.selection.model_dump())


def has_longitudinal_channels(channels) -> bool:
    """Speed, a measured grade (accel_x or GNSS altitude) and a torque: when the default pipeline
    adds the longitudinal step (an engine torque, or J1939's percent torque, with a gear or the
    gearbox's ratio will do).  A pipeline that names the step also runs it without a grade
    sensor, estimating the grade with the mass (``grade: joint``)."""
    engine = "engine_torque" in channels or "engine_torque_fraction" in channels
    ratio = "gear" in channels or "gear_ratio" in channels
    grade = "accel_x" in channels or "altitude" in channels
    return "speed" in channels and grade and ("wheel_torque" in channels or (engine and ratio))


RANKS = {"longitudinal_hybrid": 0, "longitudinal": 1}


def standing_still(cols: dict, min_speed_mps: float | None) -> str | None:
    """Why a trip cannot give a mass from its dynamics when the vehicle never drove (a parked or
    idling truck: the usual short logger file), else ``None``."""
    if "speed" not in cols:
        return None
    v = np.asarray(cols["speed"], float)
    v = v[np.isfinite(v)]
    top = float(v.max()) if v.size else 0.0
    if top >= (min_speed_mps or 0.5):
        return None
    dur = float(cols["t"][-1] - cols["t"][0]) if len(cols.get("t", [])) > 1 else 0.0
    return (f"the vehicle did not drive (top speed {3.6 * top:.1f} km/h over {dur:.0f} s, the selection needs "
            f"{3.6 * (min_speed_mps or 0.5):.0f} km/h): a mass from the powertrain needs driving")


class LongitudinalStep(Step):
    name = "longitudinal"
    Options = LongitudinalOptions

    def needs(self, options) -> tuple[str, ...]:
        return LONGITUDINAL_CHANNELS

    def default(self, channels):
        return [LongitudinalOptions()] if has_longitudinal_channels(channels) else []

    def run(self, trip, st: LongitudinalOptions, context) -> StepResult:
        still = standing_still(trip.columns, st.selection.min_speed_mps)
        if still:
            raise StepUnavailable(MissingChannelError(f"longitudinal: {still}"))
        try:
            return StepResult(estimates={k: Estimate(r, "powertrain", RANKS.get(k, 5))
                                         for k, r in run_longitudinal(trip.columns, trip.rate_hz, context.vehicle,
                                                                      st).items()})
        except (MissingChannelError, ArtifactError) as exc:
            raise StepUnavailable(exc) from None


def run_longitudinal(cols: dict, fs_hz: float, vehicle, st: LongitudinalOptions, models: dict | None = None) -> dict:
    """``{"longitudinal": result[, "longitudinal_hybrid": result]}`` for one trip.  ``models``:
    force models to use instead of the options' (name -> ``ForceModel``; benchmarks)."""
    params = vehicle.params()
    pt = powertrain(params)
    physical = all(fm.kind == "physical" for fm in models.values()) if models else st.model == "physical"
    pitch = (vehicle.pitch_per_accel() or 0.0) if st.pitch_correction and physical else 0.0
    sig = derive(cols, fs_hz, pt, st.lowpass_hz, st.grade_lowpass_hz, st.rate_hz, st.assume_flat, st.grade, pitch)
    if pitch and sig.grade_source is not None and sig.grade_source.source.startswith("accel_x"):
        source = ("vehicle.pitch_gradient_rad_per_mps2" if vehicle.pitch_gradient_rad_per_mps2 is not None
                  else "vehicle.cg_height_m and the wheel rates")
        sig.notes.append(f"accel_x's grade allows for the body's pitch under acceleration ({1e3 * pitch:.2f} mrad per "
                         f"m/s^2: {100 * G0 * pitch:.1f} % of the acceleration, from {source})")
    sel = select(sig, st.rules())
    if models is None and st.model == "physical":
        models = {"longitudinal": physical_model(pt, Uncertainty(**st.uncertainty.model_dump()),
                                                     "gear" in cols or "gear_ratio" in cols)}
    elif models is None:
        models = load_model(Path(st.model), pt, st.signal_settings(), hybrid=st.hybrid)
    out = {}
    for key, fm in models.items():
        grade_rel = 0.0
        offset_only = sig.grade_source is not None and sig.grade_source.corr_m >= TRIP_M
        learnt = fm.kind != "physical" and offset_only  # a calibration on this vehicle absorbs a constant offset
        z = _components(sig, fm, sel.keep)
        est = LongitudinalEstimator(fm, st.memory_s, st.report_s, st.hac_lag_s, st.min_selected_s,
                                    st.max_relative_std, st.max_residual_ratio, name=key)
        if st.estimate_offset:
            est.offset_ridge = constant_force_ridge(est, z, sel.keep, sig, learnt)
        if sig.grade_source is not None and sig.grade_source.sd_rad > 0 and not learnt:  # the grade's error
            a = z[sel.keep] @ fm.coefficients()[0]
            if est.offset_ridge is not None:  # what the estimated constant leaves of a constant error
                a = a - a.sum() / (a.size + est.offset_ridge)
            grade_rel = grade_mass_rel_sd(a, sig.distance[sel.keep], sig.grade_source.sd_rad,
                                          sig.grade_source.corr_m)
            est.model = replace(fm, model_rel_sd=float(np.hypot(fm.model_rel_sd, grade_rel)))
        res = est.run(sig.t, z, sig.fs_hz, exclude=~sel.keep)
        if est.offset_ridge is not None:
            res.notes.append("a constant force (rolling resistance, constant drag, accelerometer offset) estimated "
                             "with the mass")
        res.details["selection"] = sel.report()
        if sig.grade_source is not None:
            g = sig.grade_source
            res.details["grade"] = {"source": g.source, "error_sd_rad": g.sd_rad, "correlation_m": g.corr_m,
                                    "mass_rel_sd": grade_rel}
        res.series["selected"] = (sig.t, sel.keep.astype(float))
        res.series["grade_rad"] = (sig.t, sig.grade)  # for the report's plots
        res.series["drive_torque_nm"] = (sig.t, sig.wheel_torque)
        res.notes[1:1] = sig.notes
        if sel.not_applied:
            res.notes.append("rules not applied: " + "; ".join(sel.not_applied))
        nominal = params.get("nominal_total_mass_kg")
        if res.value is not None and nominal and not 0.6 * nominal < res.value < 2.0 * nominal:
            res.flag(Flag.IMPLAUSIBLE, f"{res.value:.0f} kg is implausible for this vehicle (nominal {nominal:g} kg)")
        if st.segment_stop_s is not None:
            g = sig.grade_source
            independent = grade_rel if g is not None and g.corr_m < TRIP_M else 0.0  # a trip-long offset cancels
            segs = mass_segments(sig, sel.keep, est, fm, st, independent)
            if segs is not None:
                res.details["mass_segments"] = segs
                changes = [s for s in segs if s["payload_change"]]
                if changes:  # the trip's value is the mass after the last change: what the vehicle weighs now
                    last = [s for s in segs if s["value_kg"] is not None][-1]
                    res.notes.append("payload changed at a stop: " + "; ".join(
                        f"{s['change_kg']:+.0f} kg at {s['start_s']:.0f} s (z = {s['change_z']:.1f})" for s in changes)
                        + f"; the value is the last segment's (from {last['start_s']:.0f} s)")
                    res.value, res.std = last["value_kg"], last["std_kg"]
                    res.details["interval_95_kg"] = last["interval_95_kg"]
        out[key] = res
    return out


def constant_force_ridge(est: LongitudinalEstimator, z: np.ndarray, keep: np.ndarray, sig, learnt: bool
                         ) -> float | None:
    """The ridge (``estimator.ridge_for``) of the constant force estimated with the mass, or
    ``None``: not with the ``joint`` grade, whose stretches drop their constants already.  A
    trip-long grade offset (an IMU's) joins the prior unless a calibration learnt it."""
    g = sig.grade_source
    if g is not None and g.source == "joint":
        return None
    return est.ridge_for(z, keep, sig.fs_hz, *offset_prior(est.model, g, g is not None and g.corr_m >= TRIP_M
                                                            and not learnt))


def offset_prior(fm, grade_source, offset_grade: bool) -> tuple[float, float]:
    """The constant force's prior std as ``(N per kg, N)``: the rolling resistance's spread
    (``g sd(C_rr)`` per kg), an accelerometer offset's (``g sd_rad`` per kg, when the grade's
    error is one offset for the trip) and the constant drag's."""
    cov = fm.theta_cov
    sd_crr = float(np.sqrt(cov[0, 0])) if cov is not None else 0.0
    sd_const = float(np.sqrt(cov[1, 1])) if cov is not None else 0.0
    sd_grade = grade_source.sd_rad if offset_grade and grade_source is not None else 0.0
    return G0 * float(np.hypot(sd_crr, sd_grade)), sd_const


def _components(sig, fm, keep: np.ndarray) -> np.ndarray:
    """The regression's components; with the ``joint`` grade source, each stretch of road's
    linear trend removed (the grade an unknown per stretch, ``grade.within_stretches``)."""
    z = components(sig, fm)
    if sig.grade_source is not None and sig.grade_source.source == "joint":
        z = within_stretches(z, sig.distance, sig.t, keep, sig.grade_source.corr_m)
    return z


def mass_segments(sig, keep: np.ndarray, est: LongitudinalEstimator, fm, st, independent_rel: float = 0.0
                  ) -> list[dict] | None:
    """The mass of each stretch of driving between long stops (``longitudinal/segments.py``),
    each tested against the one before; ``None`` when the trip has no long stop.
    ``independent_rel``: the relative mass error that differs from segment to segment (a GNSS
    grade's); errors common to the trip (the force model, a calibration, an IMU's offset)
    stay out of the test."""
    stops = long_stops(sig.t, sig.speed, st.segment_stop_s)
    if not stops:
        return None
    z = _components(sig, fm, keep)
    out = []
    for a, b in segment_bounds(sig.t, stops):
        inside = (sig.t >= a) & (sig.t <= b)
        r = est.run(sig.t, z, sig.fs_hz, exclude=~(keep & inside))
        u = r.details.get("uncertainty_kg", {})
        out.append({"start_s": a, "end_s": b, "value_kg": r.value, "std_kg": r.std,
                    "interval_95_kg": r.details.get("interval_95_kg"), "selected_s": r.details.get("selected_s"),
                    "noise_kg": u.get("noise", 0.0), "model_kg": independent_rel * (r.value or 0.0)})
    return compare(out, st.z_change)
