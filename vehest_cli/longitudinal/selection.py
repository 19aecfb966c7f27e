"""Validity selection for longitudinal mass estimation (Randon et al., section 4.1: "straight
position, stabilised slope, no braking, no clutching, moderate speed, and moderate
longitudinal accelerations"; the paper kept about 1 % of its samples).

Each rule marks the samples where the force model does not hold; every marked stretch is
grown by ``margin_s`` on both sides (the filters' memory and CAN delays smear an event over
its neighbours).  A rule whose channel the trip lacks is reported as not applied, except
braking: without a ``brake`` channel, deceleration beyond ``decel_without_brake_mps2`` with no
positive wheel torque is taken as braking.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .signals import LongSignals


@dataclass(frozen=True)
class SelectionRules:
    min_speed_mps: float | None = 5.0
    max_speed_mps: float | None = 40.0
    max_accel_mps2: float | None = 1.5  # |x''|: moderate acceleration (also bounds the pitch error)
    max_yaw_rate_radps: float | None = 0.04  # rad/s: straight driving
    max_steering_rad: float | None = 0.5  # used when there is no yaw rate (steering-wheel angle)
    max_grade_rad: float | None = 0.09
    max_grade_rate_radps: float | None = 0.004  # rad/s: stabilised grade
    min_wheel_torque_nm: float | None = 0.0  # traction only (engine-braking torque is poorly known)
    decel_without_brake_mps2: float = 0.6  # m/s^2, see the module docstring
    margin_s: float = 1.0


@dataclass
class Selection:
    keep: np.ndarray  # bool per sample
    removed: dict[str, float]  # rule -> fraction of the trip it marks (rules overlap)
    not_applied: list[str] = field(default_factory=list)
    fs_hz: float = 10.0

    @property
    def kept_fraction(self) -> float:
        return float(self.keep.mean()) if self.keep.size else 0.0

    @property
    def kept_s(self) -> float:
        return float(self.keep.sum() / self.fs_hz)

    def report(self) -> dict:
        return {"kept_fraction": self.kept_fraction, "kept_s": self.kept_s,
                "removed_fraction": {k: round(v, 4) for k, v in self.removed.items()},
                "rules_not_applied": list(self.not_applied)}


def _grow(mask: np.ndarray, n: int) -> np.ndarray:
    if n <= 0 or not mask.any():
        return mask
    return np.convolve(mask.astype(float), np.ones(2 * n + 1), mode="same") > 0.5


def select(sig: LongSignals, rules: SelectionRules) -> Selection:
    """The samples where the longitudinal model holds, and what each rule removed."""
    n = sig.t.size
    raw = sig.raw
    marks: dict[str, np.ndarray] = {}
    skipped: list[str] = []
    with np.errstate(invalid="ignore"):
        marks["missing_data"] = ~(np.isfinite(sig.speed) & np.isfinite(sig.accel) & np.isfinite(sig.grade)
                                  & np.isfinite(sig.wheel_torque))
        spd = np.zeros(n, bool)
        if rules.min_speed_mps is not None:
            spd |= sig.speed < rules.min_speed_mps
        if rules.max_speed_mps is not None:
            spd |= sig.speed > rules.max_speed_mps
        marks["speed"] = spd
        if rules.max_accel_mps2 is not None:
            marks["acceleration"] = np.abs(sig.accel) > rules.max_accel_mps2
        if "brake" in raw:
            marks["braking"] = raw["brake"] > 0.5
        else:
            marks["braking"] = (sig.accel < -rules.decel_without_brake_mps2) & ~(sig.wheel_torque > 0)
            skipped.append("braking (no brake channel: inferred from deceleration without torque)")
        shift = np.zeros(n, bool)
        if "clutch" in raw:
            shift |= raw["clutch"] > 0.5
        if "gear" in raw:
            g = raw["gear"]
            shift |= ~(g >= 1)
            shift |= np.r_[False, np.diff(g) != 0] | np.r_[np.diff(g) != 0, False]
        if "clutch" not in raw and "gear" not in raw:
            skipped.append("clutch/shift (no clutch or gear channel)")
        marks["clutch_or_shift"] = shift
        if "yaw_rate" in raw and rules.max_yaw_rate_radps is not None:
            marks["not_straight"] = raw["yaw_rate"] > rules.max_yaw_rate_radps
        elif "steering_angle" in raw and rules.max_steering_rad is not None:
            marks["not_straight"] = raw["steering_angle"] > rules.max_steering_rad
        else:
            skipped.append("straight driving (no yaw_rate or steering_angle channel)")
        gr = np.zeros(n, bool)
        if rules.max_grade_rad is not None:
            gr |= np.abs(sig.grade) > rules.max_grade_rad
        if rules.max_grade_rate_radps is not None and n > 2:
            rate = np.abs(np.gradient(sig.grade, 1.0 / sig.fs_hz))
            gr |= rate > rules.max_grade_rate_radps
        marks["grade_unstable"] = gr
        if rules.min_wheel_torque_nm is not None:
            marks["low_torque"] = ~(sig.wheel_torque > rules.min_wheel_torque_nm)
    grow = int(round(rules.margin_s * sig.fs_hz))
    bad = np.zeros(n, bool)
    removed = {}
    for name, m in marks.items():
        m = m if name == "missing_data" else _grow(m, grow)
        removed[name] = float(m.mean()) if n else 0.0
        bad |= m
    return Selection(~bad, removed, skipped, sig.fs_hz)
