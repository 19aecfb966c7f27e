"""What every sprung-mass step shares: the five suspension accelerometers conditioned by the
prefilter in force, the base-excitation inputs, the braking mask, the vehicle's geometry and
prior (Pence et al.; ``models/base_excitation.py``).

A sprung estimator step subclasses :class:`SprungStep` and implements ``estimate(inputs,
options)``; the conditioning is computed once per prefilter setting and shared.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import Field, model_validator

from ..dsp.filters import decimate, lowpass, remove_bias
from ..errors import MissingChannelError
from ..estimators.base import EstimateResult, Prior
from ..models.base_excitation import RideGeometry, unsprung_inputs
from ..vehicles import RidePrior
from . import prefilter as prefilter_step
from .base import Estimate, Step, StepContext, StepOptions, StepResult, StepUnavailable

SPRUNG_CHANNELS = ("accel_z_body", "accel_z_fl", "accel_z_fr", "accel_z_rl", "accel_z_rr")


class SprungOptions(StepOptions):
    """Options every sprung estimator has: a prior that replaces the vehicle's."""

    prior: RidePrior | None = Field(None, description="replaces vehicle.prior for this estimator")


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
        if x.note:
            res.notes.append(x.note)
        pitch = getattr(options, "order", 2) == 4
        rank = self.rank_pitch if pitch and self.rank_pitch is not None else self.rank
        return StepResult(estimates={res.name: Estimate(res, "suspension", rank)})
