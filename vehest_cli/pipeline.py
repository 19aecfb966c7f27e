"""The estimation pipeline: config ``pipeline:`` steps over a TripTable.

Steps (YAML, in order)::

    pipeline:
      - prefilter: {cutoff_hz: 5, zeta: 0.7, rate_hz: 100, bias_tau_s: 20, zero_phase: false}
      - estimator: pc_ml          # pc_ml, exact_ml, rls, rtls, ekf, ukf
        order: 2                  # 4: the model with pitch (keys get the suffix _pitch)
        p: 3
      - estimator: rls
        w: 9.0

Each step's options are checked against that step's own pydantic model, so a typo is an
error naming the step (``pipeline[1].pp: Extra inputs are not permitted``).  Without a
``pipeline:`` section the default pipeline runs: the prefilter and every estimator whose
input channels the trip has (sprung mass: ``accel_z_body`` and the four ``accel_z_*``;
total mass from longitudinal dynamics, ``vehest_cli/longitudinal/step.py``: ``speed``,
``accel_x`` and ``wheel_torque`` or ``engine_torque`` + ``gear``).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from .config import Config, _format_validation_error
from .errors import ConfigError, MissingChannelError
from .estimators.base import EstimateResult
from .models.base_excitation import RideGeometry
from .longitudinal.step import LongitudinalStep
from .vehicles import vehicle_params

SPRUNG_CHANNELS = ("accel_z_body", "accel_z_fl", "accel_z_fr", "accel_z_rl", "accel_z_rr")

class _Step(BaseModel):
    model_config = ConfigDict(extra="forbid")
    optional: bool = False  # skipped (with a warning) when the trip lacks the step's channels


class PrefilterStep(_Step):
    cutoff_hz: float = Field(5.0, gt=0)
    zeta: float = Field(0.7, gt=0)
    rate_hz: float = Field(100.0, gt=0)
    bias_tau_s: float = Field(20.0, gt=0)
    zero_phase: bool = False
    max_long_accel: float | None = Field(1.0, gt=0)  # m/s^2: leave out harder braking/acceleration
    exclude_margin_s: float = Field(2.0, ge=0)


class PriorModel(_Step):
    mass_mean: float
    mass_spread: float = Field(gt=0)
    damping_mean: float
    damping_spread: float = Field(gt=0)

    @model_validator(mode="after")
    def _positive(self):
        if self.mass_mean - self.mass_spread <= 0:
            raise ValueError("mass_mean - mass_spread must be > 0 (a lower bound <= 0 makes the PC system unstable)")
        if self.damping_mean - self.damping_spread <= 0:
            raise ValueError("damping_mean - damping_spread must be > 0")
        return self


class PcMlStep(_Step):
    estimator: Literal["pc_ml"]
    order: Literal[2, 4] = 2
    p: int | Literal["auto"] = "auto"  # auto: 3, 5, 7, 9 until the estimate moves < tolerance
    p_tolerance: float = Field(0.01, gt=0)
    prior: PriorModel | None = None
    check_order: bool = True  # fixed p: also run p + 2 and report how far the estimate moves

    @model_validator(mode="after")
    def _p_range(self):
        if self.p != "auto" and not 1 <= int(self.p) <= 9:
            raise ValueError("p must be 1..9 or 'auto'")
        return self


class ExactMlStep(_Step):
    estimator: Literal["exact_ml"]
    order: Literal[2, 4] = 2
    prior: PriorModel | None = None
    n_mass: int = Field(41, ge=5)
    n_damping: int = Field(21, ge=5)


class RegressorStep(_Step):
    estimator: Literal["rls", "rtls"]
    w: float = Field(9.0, gt=0)
    zeta: float = Field(0.7, gt=0)
    forgetting: float = Field(1.0, gt=0, le=1)


class KalmanStep(_Step):
    estimator: Literal["ekf", "ukf"]
    r: float = Field(0.2, gt=0)
    q_param: float = Field(1e-5, ge=0)
    p_param: float = Field(0.02, gt=0)


STEP_MODELS = {"pc_ml": PcMlStep, "exact_ml": ExactMlStep, "rls": RegressorStep, "rtls": RegressorStep,
               "ekf": KalmanStep, "ukf": KalmanStep, "longitudinal": LongitudinalStep}
DEFAULT_ESTIMATORS = [{"estimator": "pc_ml"}, {"estimator": "pc_ml", "order": 4}, {"estimator": "exact_ml"},
                      {"estimator": "rls"}, {"estimator": "rtls"}, {"estimator": "ekf"}, {"estimator": "ukf"}]


def has_longitudinal_channels(channels) -> bool:
    """Speed, the IMU's accel_x and a torque: what the default pipeline's longitudinal step needs."""
    return ("speed" in channels and "accel_x" in channels
            and ("wheel_torque" in channels or ("engine_torque" in channels and "gear" in channels)))


def parse_pipeline(cfg: Config, channels: list[str]) -> tuple[PrefilterStep, list[_Step]]:
    """Validated steps; without ``pipeline:``, the default one for the channels present."""
    raw = cfg.pipeline
    default = raw is None
    if default:
        raw = [{"prefilter": {}}] + (DEFAULT_ESTIMATORS if all(c in channels for c in SPRUNG_CHANNELS) else [])
        if has_longitudinal_channels(channels):
            raw.append({"estimator": "longitudinal"})
    prefilter = PrefilterStep()
    steps: list[_Step] = []
    for i, item in enumerate(raw):
        where = f"pipeline[{i}]"
        if not isinstance(item, dict):
            raise ConfigError(f"{where}: a step is a mapping, e.g. {{estimator: pc_ml}}")
        try:
            if "prefilter" in item:
                prefilter = PrefilterStep.model_validate(item["prefilter"] or {})
            elif "terrain" in item:
                from .terrain.step import TerrainStep

                steps.append(TerrainStep.model_validate({**(item["terrain"] or {}),
                                                         **{k: v for k, v in item.items() if k != "terrain"}}))
            elif "estimator" in item:
                name = item["estimator"]
                if name not in STEP_MODELS:
                    raise ConfigError(f"{where}.estimator: unknown '{name}' (known: {', '.join(STEP_MODELS)})")
                steps.append(STEP_MODELS[name].model_validate(item))
            else:
                raise ConfigError(f"{where}: expected 'prefilter', 'estimator' or 'terrain'")
        except ValidationError as exc:
            raise ConfigError(_format_validation_error(exc, where).replace(f"{where}: ", f"{where}.", 1)) from None
    return prefilter, steps


def vehicle_geometry(cfg: Config) -> tuple[RideGeometry, dict, float]:
    """(geometry, prior dict, unsprung mass) from ``vehicle:`` (a preset and overrides)."""
    base = vehicle_params(cfg)
    need = ("spring_front_npm", "spring_rear_npm", "wheelbase_m", "cg_to_front_m")
    missing = [k for k in need if k not in base]
    if missing:
        raise ConfigError(f"vehicle: missing {', '.join(missing)} (or set vehicle.preset: altima | bmw325 | light_truck)")
    geo = RideGeometry(float(base["spring_front_npm"]), float(base["spring_rear_npm"]), float(base["cg_to_front_m"]),
                       float(base["wheelbase_m"]), float(base.get("pitch_gyration_m", 1.2)))
    return geo, dict(base.get("prior", {})), float(base.get("unsprung_mass_kg", 0.0))


def condition(trip_cols: dict, fs_hz: float, pre: PrefilterStep) -> tuple[np.ndarray, dict]:
    """Gravity/bias removal, low-pass and decimation of the suspension accelerometers."""
    from .dsp.filters import decimate, lowpass, remove_bias

    factor = max(1, int(round(fs_hz / pre.rate_hz)))
    out = {}
    for ch in SPRUNG_CHANNELS:
        x = remove_bias(np.asarray(trip_cols[ch], float), fs_hz, pre.bias_tau_s, pre.zero_phase)
        out[ch] = decimate(lowpass(x, fs_hz, pre.cutoff_hz, pre.zeta, pre.zero_phase), factor)
    return decimate(np.asarray(trip_cols["t"], float), factor), out


def _pc_ml(geo, prior, st: PcMlStep, t, u, y, fs, exclude=None) -> EstimateResult:
    """PC-ML at a fixed p (with a p + 2 check), or raising p until the estimate stops moving
    (the paper's advice), reporting every step's estimate in the notes."""
    from .estimators.pc_ml import PcMlEstimator

    if st.p != "auto":
        res = PcMlEstimator(geo, prior, order=st.order, p=int(st.p)).run(t, u, y, fs, exclude)
        if st.check_order and res.value is not None:
            hi = PcMlEstimator(geo, prior, order=st.order, p=int(st.p) + 2).run(t, u, y, fs, exclude)
            if hi.value is not None:
                moved = (hi.value - res.value) / res.value
                res.notes.append(f"truncation check: p={int(st.p) + 2} moves the estimate by {100 * moved:+.1f} %"
                                 + (" - raise p" if abs(moved) > 0.02 else ""))
                res.final_extras["pc_order_check_pct"] = 100 * moved
        return res
    history, res = [], None
    for p in (3, 5, 7, 9):
        nxt = PcMlEstimator(geo, prior, order=st.order, p=p).run(t, u, y, fs, exclude)
        if nxt.value is None:
            return nxt if res is None else res
        history.append((p, nxt.value))
        done = res is not None and abs(nxt.value - res.value) <= st.p_tolerance * abs(res.value)
        res = nxt
        if done:
            break
    steps = ", ".join(f"p={p}: {v:.0f} kg" for p, v in history)
    moved = (history[-1][1] - history[-2][1]) / history[-2][1] if len(history) > 1 else 0.0
    res.notes.append(f"truncation order auto: {steps}"
                     + ("" if abs(moved) <= st.p_tolerance else " - still moving at p=9"))
    res.final_extras["pc_order"] = float(history[-1][0])
    res.final_extras["pc_order_check_pct"] = 100 * moved
    return res


def hard_longitudinal(trip_cols: dict, fs_hz: float, pre: PrefilterStep, n: int) -> np.ndarray | None:
    """Samples (at the estimation rate) within ``exclude_margin_s`` of a longitudinal
    acceleration beyond ``max_long_accel``: braking and launches pitch the body through load
    transfer, an input the base-excitation models do not have.  The acceleration is the
    derivative of the (1 Hz low-passed) speed: an IMU's ``accel_x`` would also feel the body's
    pitch angle, and so mask the very bumps that excite the ride."""
    from .dsp.filters import decimate, lowpass

    if pre.max_long_accel is None or "speed" not in trip_cols:
        return None
    v = lowpass(np.asarray(trip_cols["speed"], float), fs_hz, 1.0, 0.7)
    ax = np.gradient(np.nan_to_num(v), 1.0 / fs_hz)
    factor = max(1, int(round(fs_hz / pre.rate_hz)))
    hard = decimate(np.abs(ax) > pre.max_long_accel, factor)[:n]
    grow = int(pre.exclude_margin_s * fs_hz / factor)
    if grow and hard.any():
        hard = np.convolve(hard.astype(float), np.ones(2 * grow + 1), mode="same") > 0
    return hard


def run_sprung(trip_cols: dict, fs_hz: float, cfg: Config, pre: PrefilterStep, steps: list[_Step],
               status=None) -> dict[str, EstimateResult]:
    """Run the estimator steps; ``status(text)`` (optional) is told which one is running."""
    from .estimators.exact_ml import ExactMlEstimator
    from .estimators.kalman import KalmanEstimator
    from .estimators.pc_ml import Prior
    from .estimators.regressors import RegressorEstimator
    from .models.base_excitation import unsprung_inputs

    missing = [c for c in SPRUNG_CHANNELS if c not in trip_cols]
    if missing and steps and all(st.optional for st in steps):
        return {}
    if missing and steps:
        raise MissingChannelError(
            f"sprung-mass estimation needs {', '.join(missing)}; add to the config, e.g.\n"
            f"  channels:\n    {missing[0]}: {{signal: MESSAGE.SIGNAL}}")
    geo, prior_cfg, _ = vehicle_geometry(cfg)
    t, acc = condition(trip_cols, fs_hz, pre)
    fs = fs_hz / max(1, int(round(fs_hz / pre.rate_hz)))
    zu, thu = unsprung_inputs(geo, acc["accel_z_fl"], acc["accel_z_fr"], acc["accel_z_rl"], acc["accel_z_rr"])
    y = acc["accel_z_body"]
    exclude = hard_longitudinal(trip_cols, fs_hz, pre, y.size)
    note = None
    if exclude is not None and exclude.any():
        note = (f"left out {exclude.sum() / fs:.0f} s of braking/acceleration beyond "
                f"{pre.max_long_accel:g} m/s^2 (prefilter.max_long_accel)")
    results: dict[str, EstimateResult] = {}
    for st in steps:
        if status is not None:
            status(f"estimating: {st.estimator}" + (f" (order {st.order})" if getattr(st, "order", 2) == 4 else ""))
        prior = Prior(**((st.prior.model_dump() if getattr(st, "prior", None) else None) or prior_cfg or {}))
        if isinstance(st, PcMlStep):
            u = zu[:, None] if st.order == 2 else np.column_stack([zu, thu])
            res = _pc_ml(geo, prior, st, t, u, y, fs, exclude)
        elif isinstance(st, ExactMlStep):
            u = zu[:, None] if st.order == 2 else np.column_stack([zu, thu])
            res = ExactMlEstimator(geo, prior, order=st.order, n_mass=st.n_mass, n_damping=st.n_damping).run(
                t, u, y, fs, exclude)
        elif isinstance(st, RegressorStep):
            res = RegressorEstimator(geo, st.estimator, st.w, st.zeta, st.forgetting, prior.mass_mean,
                                     prior.damping_mean).run(t, zu, y, fs, exclude)
        else:
            res = KalmanEstimator(geo, st.estimator, prior.mass_mean, prior.damping_mean, st.r,
                                  q_param=st.q_param, p_param=st.p_param).run(t, zu, y, fs, exclude)
        if note:
            res.notes.append(note)
        key = res.name
        if key in results:
            key = f"{key}_{len(results)}"
        results[key] = res
    return results
