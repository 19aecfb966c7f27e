"""The ``longitudinal`` pipeline step: config model and runner (derive -> select -> force
model -> RLS).

    pipeline:
      - estimator: longitudinal
        model: physical            # or the folder written by `vehest calibrate-longitudinal`
        hybrid: true               # with a calibrated folder: also `longitudinal_hybrid`
        lowpass_hz: 0.5            # every signal, before selection (Randon: 3 Hz then 0.3 Hz)
        grade_lowpass_hz: 0.2
        rate_hz: 10                # estimation rate (the paper's CAN rate)
        memory_s: 600              # RLS forgetting: memory in seconds of selected driving (null: none)
        assume_flat: false         # no accel_x: take the grade as zero
        selection: {min_speed_mps: 5, max_accel_mps2: 1.5, max_yaw_rate: 0.04, ...}
        uncertainty: {torque_gain: 0.05, rotating_mass: 0.2, cda: 0.1, rolling_resistance: 0.2}
        min_selected_s: 60         # less selected driving: no number, and the summary says why
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from ..errors import ConfigError
from .force_model import Uncertainty
from .selection import SelectionRules
from .signals import Powertrain

LONGITUDINAL_CHANNELS = ("speed", "accel_x")


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class SelectionModel(_Strict):
    min_speed_mps: float | None = 5.0
    max_speed_mps: float | None = 40.0
    max_accel_mps2: float | None = 1.5
    max_yaw_rate: float | None = 0.04
    max_steering_rad: float | None = 0.5
    max_grade_rad: float | None = 0.09
    max_grade_rate: float | None = 0.004
    min_wheel_torque_nm: float | None = 0.0
    decel_without_brake: float = 0.6
    margin_s: float = Field(1.0, ge=0)


class UncertaintyModel(_Strict):
    torque_gain: float = Field(0.05, ge=0)
    rotating_mass: float = Field(0.2, ge=0)
    cda: float = Field(0.1, ge=0)
    rolling_resistance: float = Field(0.2, ge=0)
    constant_n: float = Field(30.0, ge=0)


class LongitudinalStep(_Strict):
    estimator: Literal["longitudinal"]
    optional: bool = False
    model: str = "physical"
    hybrid: bool = True
    lowpass_hz: float = Field(0.5, gt=0)
    grade_lowpass_hz: float = Field(0.2, gt=0)
    rate_hz: float = Field(10.0, gt=0)
    memory_s: float | None = Field(600.0, gt=0)
    assume_flat: bool = False
    selection: SelectionModel = SelectionModel()
    uncertainty: UncertaintyModel = UncertaintyModel()
    min_selected_s: float = Field(60.0, ge=0)
    max_relative_std: float = Field(0.25, gt=0)
    max_residual_ratio: float = Field(0.6, gt=0)
    hac_lag_s: float = Field(10.0, ge=0)
    report_s: float = Field(5.0, gt=0)

    def signal_settings(self) -> dict:
        """What a calibrated model must have been trained with."""
        return {"lowpass_hz": self.lowpass_hz, "grade_lowpass_hz": self.grade_lowpass_hz, "rate_hz": self.rate_hz}

    def rules(self) -> SelectionRules:
        return SelectionRules(**self.selection.model_dump())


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


def run_longitudinal(cols: dict, fs_hz: float, cfg, st: LongitudinalStep, base_dir: Path | None = None) -> dict:
    """``{"longitudinal": result[, "longitudinal_hybrid": result]}`` for one trip."""
    from ..estimators.longitudinal import LongitudinalEstimator
    from ..vehicles import vehicle_params
    from .artifact import load_model
    from .force_model import components, physical_model
    from .selection import select
    from .signals import derive

    params = vehicle_params(cfg)
    pt = powertrain(params)
    sig = derive(cols, fs_hz, pt, st.lowpass_hz, st.grade_lowpass_hz, st.rate_hz, st.assume_flat)
    sel = select(sig, st.rules())
    if st.model == "physical":
        models = {"longitudinal": physical_model(pt, Uncertainty(**st.uncertainty.model_dump()), "gear" in cols)}
    else:
        path = Path(st.model)
        if not path.is_absolute() and base_dir is not None:
            path = base_dir / path
        models = load_model(path, pt, st.signal_settings(), hybrid=st.hybrid)
    out = {}
    for key, fm in models.items():
        est = LongitudinalEstimator(fm, st.memory_s, st.report_s, st.hac_lag_s, st.min_selected_s,
                                    st.max_relative_std, st.max_residual_ratio, name=key)
        res = est.run(sig.t, components(sig, fm), sel.keep, sig.fs_hz)
        res.details["selection"] = sel.report()
        res.series["selected"] = (sig.t, sel.keep.astype(float))
        res.notes[1:1] = sig.notes
        if sel.not_applied:
            res.notes.append("rules not applied: " + "; ".join(sel.not_applied))
        nominal = params.get("nominal_total_mass_kg")
        if res.value is not None and nominal and not 0.6 * nominal < res.value < 2.0 * nominal:
            res.details["flags"].append("implausible")
            res.notes.append(f"{res.value:.0f} kg is implausible for this vehicle (nominal {nominal:g} kg)")
        out[key] = res
    return out
