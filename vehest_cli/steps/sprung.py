"""What every sprung-mass step shares: the five suspension accelerometers conditioned by the
prefilter in force, the base-excitation inputs, the braking mask, the vehicle's geometry and
prior (Pence et al.; ``models/base_excitation.py``).

A sprung estimator step subclasses :class:`SprungStep` and implements ``estimate(inputs,
options)``; the conditioning is computed once per prefilter setting and shared.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from pydantic import Field, model_validator

from ..dsp.filters import decimate, lowpass, remove_bias
from ..errors import MissingChannelError
from ..estimators.base import EstimateResult, Prior
from ..flags import Flag
from ..models.base_excitation import RideGeometry, unsprung_inputs
from ..models.springs import amplification
from ..vehicles import RidePrior
from . import prefilter as prefilter_step
from .base import Estimate, Step, StepContext, StepOptions, StepResult, StepUnavailable

SPRUNG_CHANNELS = ("accel_z_body", "accel_z_fl", "accel_z_fr", "accel_z_rl", "accel_z_rr")


class SprungOptions(StepOptions):
    """Options every sprung estimator has: a prior that replaces the vehicle's."""

    prior: RidePrior | None = Field(None, description="replaces vehicle.prior for this estimator")
    model_floor: float | None = Field(None, ge=0, le=0.5, description="relative model error added to the "
                                      "interval; null: the one measured for this estimator (MODEL_FLOOR)")


class OrderOptions(SprungOptions):
    order: int = Field(2, description="2: heave only; 4: with pitch (the key gets the suffix _pitch)")

    @model_validator(mode="after")
    def _order(self):
        if self.order not in (2, 4):
            raise ValueError("order must be 2 or 4")
        return self


@dataclass
class SprungInputs:
    """The estimators' inputs at the estimation rate ``fs_hz``: time ``t`` [s], unsprung heave
    and pitch accelerations ``zu``, ``thu``, body acceleration ``y`` [m/s^2] (gaps NaN), the
    samples to leave out of the costs, the geometry and prior, and a note for the results."""

    t: np.ndarray
    zu: np.ndarray
    thu: np.ndarray
    y: np.ndarray
    fs_hz: float
    exclude: np.ndarray | None
    geometry: RideGeometry
    prior: Prior
    note: str | None

    def u(self, order: int) -> np.ndarray:
        return self.zu[:, None] if order == 2 else np.column_stack([self.zu, self.thu])


def condition(trip_cols: dict, fs_hz: float, pre) -> tuple[np.ndarray, dict]:
    """Gravity/bias removal, low-pass and decimation of the suspension accelerometers."""
    factor = max(1, int(round(fs_hz / pre.rate_hz)))
    out = {}
    for ch in SPRUNG_CHANNELS:
        x = remove_bias(np.asarray(trip_cols[ch], float), fs_hz, pre.bias_tau_s, pre.zero_phase)
        out[ch] = decimate(lowpass(x, fs_hz, pre.cutoff_hz, pre.zeta, pre.zero_phase), factor)
    return decimate(np.asarray(trip_cols["t"], float), factor), out


def hard_longitudinal(trip_cols: dict, fs_hz: float, pre, n: int) -> np.ndarray | None:
    """Samples (at the estimation rate) within ``exclude_margin_s`` of a longitudinal
    acceleration beyond ``max_long_accel_mps2``: braking and launches pitch the body through
    load transfer, an input the base-excitation models do not have.  The acceleration is the
    derivative of the (1 Hz low-passed) speed: an IMU's ``accel_x`` would also feel the body's
    pitch angle, and so mask the very bumps that excite the ride."""
    if pre.max_long_accel_mps2 is None or "speed" not in trip_cols:
        return None
    v = lowpass(np.asarray(trip_cols["speed"], float), fs_hz, 1.0, 0.7)
    ax = np.gradient(np.nan_to_num(v), 1.0 / fs_hz)
    factor = max(1, int(round(fs_hz / pre.rate_hz)))
    hard = decimate(np.abs(ax) > pre.max_long_accel_mps2, factor)[:n]
    grow = int(pre.exclude_margin_s * fs_hz / factor)
    if grow and hard.any():
        hard = np.convolve(hard.astype(float), np.ones(2 * grow + 1), mode="same") > 0
    return hard


def sprung_inputs(trip, pre, vehicle) -> SprungInputs:
    cols, fs_hz = trip.columns, trip.rate_hz
    geo = vehicle.ride_geometry()
    t, acc = condition(cols, fs_hz, pre)
    fs = fs_hz / max(1, int(round(fs_hz / pre.rate_hz)))
    zu, thu = unsprung_inputs(geo, acc["accel_z_fl"], acc["accel_z_fr"], acc["accel_z_rl"], acc["accel_z_rr"])
    y = acc["accel_z_body"]
    exclude = hard_longitudinal(cols, fs_hz, pre, y.size)
    note = None
    if exclude is not None and exclude.any():
        note = (f"left out {exclude.sum() / fs:.0f} s of braking/acceleration beyond "
                f"{pre.max_long_accel_mps2:g} m/s^2 (prefilter.max_long_accel_mps2)")
    return SprungInputs(t, zu, thu, y, fs, exclude, geo, vehicle.ride_prior(), note)


class SprungStep(Step):
    """A sprung-mass estimator step.  Subclasses set ``name``, ``Options``, ``rank`` (its place
    in the fusion's preference among sprung estimators, 0 best; ``rank_pitch`` for order 4)
    and implement :meth:`estimate`."""

    rank: int = 50
    rank_pitch: int | None = None

    def needs(self, options) -> tuple[str, ...]:
        return SPRUNG_CHANNELS

    def label(self, options) -> str:
        return self.name + (" (order 4)" if getattr(options, "order", 2) == 4 else "")

    def default(self, channels):
        return [self.Options()] if all(c in channels for c in SPRUNG_CHANNELS) else []

    def estimate(self, x: SprungInputs, prior: Prior, options) -> EstimateResult:  # pragma: no cover
        raise NotImplementedError

    def run(self, trip, options, context: StepContext) -> StepResult:
        missing = [c for c in SPRUNG_CHANNELS if c not in trip.columns]
        if missing:
            raise StepUnavailable(MissingChannelError(
                f"sprung-mass estimation needs {', '.join(missing)}, which the trip lacks; map them under "
                f"channels:, e.g.\n"
                f"  channels:\n    {missing[0]}: {{signal: MESSAGE.SIGNAL}}"))
        pre = prefilter_step.current(context)
        x = context.memo(("sprung_inputs", pre.model_dump_json()), lambda: sprung_inputs(trip, pre, context.vehicle))
        prior = options.prior.prior() if options.prior is not None else x.prior
        res = self.estimate(x, prior, options)
        res = at_operating_point(self, x, prior, options, context.vehicle, res)
        if x.note:
            res.notes.append(x.note)
        pitch = getattr(options, "order", 2) == 4
        rank = self.rank_pitch if pitch and self.rank_pitch is not None else self.rank
        return StepResult(estimates={res.name: Estimate(res, "suspension", rank)})


def scaled_fixed_point(vehicle, geo: RideGeometry, m_kg: float) -> float:
    """The mass at which the rates agree with the answer, had the estimator seen them: the ride
    fixes ``k/m``, so an answer ``m`` at heave rate ``K`` would be ``m K(m*) / K`` at the rates of
    ``m*``; solve ``m* K = m K(m*)`` by bisection on the spring law (no estimator run).  The
    step then reruns the estimator at ``m*``'s rates to check."""
    k_now = geo.spring_front_npm + geo.spring_rear_npm

    def gap(m_star: float) -> float:
        g = vehicle.ride_geometry(m_star)
        return m_star * k_now - m_kg * (g.spring_front_npm + g.spring_rear_npm)

    lo, hi = 0.3 * m_kg, 3.0 * m_kg
    if gap(lo) > 0 or gap(hi) < 0:  # no crossing in range (an elasticity near 1): the plain update
        return m_kg
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        if gap(mid) < 0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


# The relative error each estimator's own interval does not explain, ``sqrt(mean(e^2 / a^2 -
# (s_fit / m)^2 - s_rate^2))`` with the fit's std ``s_fit``, the rate tolerance and the load
# amplification ``a``, the larger of two tuning sets' (randomised vehicles, loads and springs, the
# springs' law and the rates' 3 % tolerance in the config): the 12 tuning trips of
# benchmarks/bench_sprung_random.py (2-minute single-terrain runs) and the first 15 of
# benchmarks/bench_fusion_random.py (8-minute mixed routes with grades, stops and turns).
# Measured 2026-12-18 (twelfth session: the damping no longer held inside the prior, and the
# light truck's prior holding its own dampers): pc_ml 12.3 / 5.5 % (the 2nd-order model, without
# pitch, reads the long-wheelbase light truck 16-69 % high once its damping is free), pc_ml_pitch
# 0 / 2.2 %, rls 10.8 / 12.8 %, rtls 8.4 % (the sprung benchmark only), ekf 3.7 / 6.5 %.  Each is
# scored on the other trips of its benchmark (docs/benchmarks.md).  Exact ML shares PC-ML's floor
# of the same order (the same likelihood; since its grid's joint minimum, the 4th-order answers
# agree within 0.1 point on average, and exact ML pitch, not in the fusion pipeline, had only the
# sprung benchmark's 0 and covered 88 % held out with it), the UKF the EKF's.
MODEL_FLOOR = {"pc_ml": 0.123, "exact_ml": 0.123, "pc_ml_pitch": 0.022, "exact_ml_pitch": 0.022, "rls": 0.128,
               "rtls": 0.084, "ekf": 0.065, "ukf": 0.065}


RATE_TOLERANCE = 0.002  # the iteration stops when the wheel rates move less than this (relative)
MAX_RATE_ITERATIONS = 4
MAX_ELASTICITY = 0.8  # beyond: the ride frequency hardly changes with the load


def at_operating_point(step, x: SprungInputs, prior, options, vehicle, res: EstimateResult) -> EstimateResult:
    """Mass and spring rates made consistent, and the rate's uncertainty in the interval
    (``models/springs.py``).  With springs that follow the load, the estimate is rerun with the
    wheel rates at the corner loads of the mass it implies (:func:`scaled_fixed_point`), until
    the rates move less than ``RATE_TOLERANCE`` (two or three runs).  Then
    ``sd = sqrt(sd_fit^2 + (spring_rate_sd m)^2 + (floor m)^2) / (1 - e)`` with the rate's load
    elasticity ``e`` and the estimator's measured model floor (``MODEL_FLOOR``): the
    base-excitation response fixes only ``k/m``, so a rate error is the same error in the mass,
    amplified where the rate itself grows with the mass; beyond ``e = MAX_ELASTICITY`` no number
    (``ride_cannot_weigh``).  The trace's band gets the same terms."""
    if res.value is None:
        return res
    moves = []
    if vehicle.springs_follow_load and vehicle.rate_elasticity(float(res.value)) <= MAX_ELASTICITY:
        for _ in range(MAX_RATE_ITERATIONS):
            geo = vehicle.ride_geometry(scaled_fixed_point(vehicle, x.geometry, float(res.value)))
            move = max(abs(geo.spring_front_npm / x.geometry.spring_front_npm - 1),
                       abs(geo.spring_rear_npm / x.geometry.spring_rear_npm - 1))
            if move < RATE_TOLERANCE:
                break
            x = replace(x, geometry=geo)
            nxt = step.estimate(x, prior, options)
            moves.append(f"{nxt.value:.0f} kg at {geo.spring_front_npm:.0f}/{geo.spring_rear_npm:.0f} N/m"
                         if nxt.value is not None else "no estimate")
            if nxt.value is None:
                return nxt
            res = nxt
    m = float(res.value)
    e = vehicle.rate_elasticity(m)
    geo = x.geometry
    res.details["springs"] = {"front_wheel_rate_npm": geo.spring_front_npm, "rear_wheel_rate_npm": geo.spring_rear_npm,
                              "rate_sd": vehicle.spring_rate_sd, "load_elasticity": e,
                              "iterations": len(moves), "fit_std_kg": res.std}
    if moves:
        res.notes.append("spring rates at the estimated load: " + "; ".join(moves))
    if e > MAX_ELASTICITY:
        res.flag(Flag.RIDE_CANNOT_WEIGH, f"the wheel rate grows as load^{e:.2f} here: the ride frequency hardly "
                 "depends on the mass (an air spring?), so the ride cannot weigh this vehicle; no estimate")
        res.value, res.std, res.insufficient_excitation = None, None, True
        return res
    if res.std is not None:
        amp = amplification(e)
        floor = options.model_floor if options.model_floor is not None else (MODEL_FLOOR.get(res.name) or 0.0)
        rel2 = vehicle.spring_rate_sd ** 2 + floor ** 2
        res.std = float(amp * np.sqrt(res.std ** 2 + rel2 * m ** 2))
        if res.trace_std.size:
            res.trace_std = amp * np.sqrt(res.trace_std ** 2 + rel2 * res.trace_value ** 2)
        res.details["springs"]["amplification"] = amp
        res.details["model_floor"] = floor
    return res
