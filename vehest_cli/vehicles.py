"""The ``vehicle:`` section, typed: presets (what the estimators know of each vehicle, from
spec sheets; the simulator keeps its own in ``sim/vehicle.py``) merged under the config's
values at load, every key validated, every unit in its key's name.

Ride (Pence et al.): spring rates per corner, wheelbase, c.g. position, pitch radius of
gyration, unsprung mass, sprung-mass and damping priors.  Powertrain (Randon et al.): wheel
radius, gear ratios, final drive, driveline efficiency, wheel and engine inertia, CdA,
rolling resistance, nominal total mass (for plausibility checks).  Terrain (Ward and
Iagnemma): the quarter car of one corner.

A preset is merged key by key (a ``prior:`` or ``quarter_car:`` given in the config replaces
the preset's whole block).  An unknown key is an error naming the closest valid one.
"""

from __future__ import annotations

import difflib
import math
from typing import Any

from pydantic import AliasChoices, BaseModel, ConfigDict, Field, model_validator

from .errors import ConfigError
from .models.base_excitation import DEFAULT_PRIOR, Prior, RideGeometry, prior_for
from .models.springs import SpringLaw, load_elasticity, wheel_rates

_SEDAN_POWERTRAIN = {"wheel_radius_m": 0.315, "gear_ratios": [3.58, 2.02, 1.35, 1.03, 0.81, 0.67],
                     "final_drive": 3.91, "driveline_efficiency": 0.92, "wheel_inertia_kgm2": 4.4,
                     "engine_inertia_kgm2": 0.18, "cda_m2": 0.68, "rolling_resistance": 0.011}

VEHICLE_PRESETS = {
    "altima": {"spring_front_npm": 41_800.0, "spring_rear_npm": 31_700.0, "wheelbase_m": 2.59,
               "cg_to_front_m": 2.59 * 0.38, "pitch_gyration_m": 1.2, "unsprung_mass_kg": 164.0,
               "prior": {"mass_mean_kg": 1400.0, "mass_spread_kg": 700.0, "damping_mean_nspm": 8000.0,
                         "damping_spread_nspm": 7500.0},
               **_SEDAN_POWERTRAIN, "nominal_total_mass_kg": 1460.0,
               "cg_height_m": 0.52,  # a typical sedan's (Gillespie: 0.5-0.56 m)
               "quarter_car": {"sprung_kg": 324.0, "unsprung_kg": 41.0, "spring_npm": 36_750.0,
                               "damper_nspm": 2_850.0, "tyre_npm": 220_000.0, "tyre_damping_nspm": 150.0}},
    "bmw325": {"spring_front_npm": 25_000.0, "spring_rear_npm": 25_000.0, "wheelbase_m": 2.57,
               "cg_to_front_m": 1.25, "pitch_gyration_m": 1.2, "unsprung_mass_kg": 130.0,
               "prior": {"mass_mean_kg": 1300.0, "mass_spread_kg": 650.0, "damping_mean_nspm": 5000.0,
                         "damping_spread_nspm": 4500.0},
               **_SEDAN_POWERTRAIN, "wheel_radius_m": 0.30, "gear_ratios": [3.83, 2.20, 1.40, 1.00, 0.81],
               "final_drive": 3.73, "nominal_total_mass_kg": 1430.0,
               "cg_height_m": 0.52,  # a typical sedan's (Gillespie: 0.5-0.56 m)
               # Ward and Iagnemma's m_s, m_us, B_t; the paper lost K_s, K_t, B_s (typical values)
               "quarter_car": {"sprung_kg": 325.0, "unsprung_kg": 32.5, "spring_npm": 25_000.0,
                               "damper_nspm": 1_800.0, "tyre_npm": 200_000.0, "tyre_damping_nspm": 50.0}},
    "light_truck": {"spring_front_npm": 75_000.0, "spring_rear_npm": 110_000.0, "wheelbase_m": 3.45,
                    "cg_to_front_m": 1.6, "pitch_gyration_m": 1.5, "unsprung_mass_kg": 330.0,
                    "prior": {"mass_mean_kg": 2600.0, "mass_spread_kg": 1300.0, "damping_mean_nspm": 26000.0,
                              "damping_spread_nspm": 18000.0},  # its four dampers 25,500 N s/m
                    **_SEDAN_POWERTRAIN, "wheel_radius_m": 0.36, "gear_ratios": [4.7, 2.6, 1.6, 1.15, 0.9, 0.75],
                    "final_drive": 3.9, "cda_m2": 1.9, "rolling_resistance": 0.012, "nominal_total_mass_kg": 2630.0,
                    "cg_height_m": 0.80,  # a loaded pickup's, typical
                    "quarter_car": {"sprung_kg": 575.0, "unsprung_kg": 82.0, "spring_npm": 92_500.0,
                                    "damper_nspm": 6_400.0, "tyre_npm": 400_000.0, "tyre_damping_nspm": 300.0}},
    # A 4x2 tractor with a 3-axle semitrailer (EU long haul): curb about 15 t, legal gross 40-44 t.
    # 12-speed AMT (ratios of a ZF TraXon 12TX direct drive), 2.64 axle, 315/70 R22.5 tyres
    # (dynamic radius 0.50 m); CdA of a tractor-trailer (Cd 0.6, 9.9 m^2); rolling resistance of
    # EU-label B/C truck tyres; all 18 wheels' inertia (about 11 kg m^2 each); engine and flywheel
    # of a 13 l engine; reference torques for when the bus does not send EC1 / RC.  The nominal
    # mass (25 t) only bounds plausibility: 15 to 50 t pass.  No ride or terrain model: trucks
    # carry no suspension accelerometers on the bus.
    "tractor_semitrailer": {"wheel_radius_m": 0.50,
                            "gear_ratios": [16.69, 12.92, 9.93, 7.67, 5.90, 4.57, 3.66, 2.83, 2.17, 1.68, 1.29, 1.00],
                            "final_drive": 2.64, "driveline_efficiency": 0.95, "wheel_inertia_kgm2": 200.0,
                            "engine_inertia_kgm2": 3.9, "cda_m2": 5.9, "rolling_resistance": 0.0055,
                            "nominal_total_mass_kg": 25_000.0, "unsprung_mass_kg": 0.0,
                            "engine_reference_torque_nm": 2600.0, "retarder_reference_torque_nm": 3500.0,
                            "engine_brake_reference_torque_nm": 2600.0},
}


def closest_key(name: str, valid) -> str:
    """`` (did you mean X?)`` for the valid key closest to ``name``, or ``''``."""
    close = difflib.get_close_matches(str(name), list(valid), n=1, cutoff=0.6)
    return f" (did you mean {close[0]}?)" if close else ""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", populate_by_name=True)

    @model_validator(mode="before")
    @classmethod
    def _known_keys(cls, raw: Any) -> Any:
        """Unknown keys name the closest valid one (pydantic's own message does not)."""
        if isinstance(raw, dict):
            valid = set()
            for name, f in cls.model_fields.items():
                valid.add(name)
                if isinstance(f.validation_alias, AliasChoices):
                    valid.update(a for a in f.validation_alias.choices if isinstance(a, str))
            for key in raw:
                if key not in valid:
                    raise ValueError(f"unknown key '{key}'{closest_key(key, sorted(cls.model_fields))}")
        return raw


class RidePrior(_Strict):
    """Uniform prior of the sprung-mass estimators: ``mean +- spread`` (the pre-unit spellings
    ``mass_mean``, ``mass_spread``, ``damping_mean``, ``damping_spread`` are accepted)."""

    mass_mean_kg: float = Field(validation_alias=AliasChoices("mass_mean_kg", "mass_mean"))
    mass_spread_kg: float = Field(gt=0, validation_alias=AliasChoices("mass_spread_kg", "mass_spread"))
    damping_mean_nspm: float = Field(validation_alias=AliasChoices("damping_mean_nspm", "damping_mean"))
    damping_spread_nspm: float = Field(gt=0, validation_alias=AliasChoices("damping_spread_nspm", "damping_spread"))

    @model_validator(mode="after")
    def _positive(self):
        try:  # the one rule, Prior.check's
            self.prior().check()
        except ConfigError as exc:
            raise ValueError(str(exc)) from None
        return self

    def prior(self) -> Prior:
        return Prior(self.mass_mean_kg, self.mass_spread_kg, self.damping_mean_nspm, self.damping_spread_nspm)


class QuarterCarParams(_Strict):
    """One corner for the terrain chain's inverse quarter car."""

    sprung_kg: float = Field(gt=0)
    unsprung_kg: float = Field(gt=0)
    spring_npm: float = Field(gt=0)
    damper_nspm: float = Field(gt=0)
    tyre_npm: float = Field(gt=0)
    tyre_damping_nspm: float = Field(ge=0)


MAX_PITCH_PER_ACCEL = 0.05  # rad per m/s^2: ten times a soft car's; pitch_gradient_rad_per_mps2's bound too


class VehicleConfig(_Strict):
    """``vehicle:``; every value optional here, each estimator says what it lacks."""

    preset: str | None = Field(None, description="altima | bmw325 | light_truck | tractor_semitrailer: spec-sheet "
                                       "values under yours")
    # ride (Pence et al.)
    spring_front_npm: float | None = Field(None, gt=0, description="spring rate per front corner")
    spring_rear_npm: float | None = Field(None, gt=0, description="spring rate per rear corner")
    spring_rated_load_front_n: float | None = Field(None, gt=0, description="the spring load at which "
                                                    "spring_front_npm holds (with spring_load_exponent)")
    spring_rated_load_rear_n: float | None = Field(None, gt=0)
    spring_load_exponent: float = Field(0.0, ge=0, lt=1, description="rate k(F) = k_rated (F / F_rated)^n: 0 a "
                                        "linear coil, 0.2-0.5 progressive, near 1 an air spring")
    spring_front_curve: list[tuple[float, float]] | None = Field(None, description="force-deflection table of a "
                                                                "front spring: [[deflection_m, force_n], ...]")
    spring_rear_curve: list[tuple[float, float]] | None = None
    motion_ratio_front: float = Field(1.0, gt=0, le=2, description="spring travel per wheel travel: wheel rate "
                                      "= ratio^2 x spring rate")
    motion_ratio_rear: float = Field(1.0, gt=0, le=2)
    spring_rate_sd: float = Field(0.05, ge=0, le=0.5, description="relative 1-sigma of the wheel rates "
                                  "(tolerance, motion ratio): a 5 % rate error is a 5 % sprung-mass error")
    wheelbase_m: float | None = Field(None, gt=0)
    cg_to_front_m: float | None = Field(None, gt=0, description="c.g. behind the front axle")
    pitch_gyration_m: float = Field(1.2, gt=0, description="pitch radius of gyration")
    damping_front_share: float | None = Field(None, gt=0, lt=1, description="the front axle's share of the "
                                              "suspension damping, C_f / (C_f + C_r), from the dampers' data; "
                                              "null: the springs' share (Pence et al.'s assumption), which "
                                              "biases the pitch models' mass when the dampers split otherwise")
    cg_height_m: float | None = Field(None, gt=0, le=5, description="c.g. height above the road: with the wheel "
                                      "rates, the body's pitch per unit acceleration, which an IMU's accel_x "
                                      "reads as grade (the longitudinal step allows for it)")
    pitch_gradient_rad_per_mps2: float | None = Field(None, ge=0, le=MAX_PITCH_PER_ACCEL, description="the body's measured pitch "
                                                      "per unit acceleration (nose up), instead of the estimate from "
                                                      "cg_height_m and the wheel rates, which neglects anti-squat "
                                                      "and anti-dive geometry")
    body_accel_x_m: float = Field(0.0, ge=-3, le=3, description="the body accelerometer this far ahead of the "
                                  "c.g. (negative: behind); the 4th-order models allow for it, the 2nd-order cannot")
    unsprung_mass_kg: float = Field(0.0, ge=0, description="added to the sprung mass for the total")
    max_gross_kg: float | None = Field(None, gt=0, le=200_000, description="the vehicle's permitted gross mass: "
                                       "vehest batch flags a trip whose 95 % interval lies wholly above it (overload)")
    prior: RidePrior | None = None
    # powertrain (Randon et al.)
    wheel_radius_m: float | None = Field(None, gt=0)
    gear_ratios: list[float] | None = None
    final_drive: float | None = Field(None, gt=0)
    driveline_efficiency: float | None = Field(None, gt=0, le=1)
    wheel_inertia_kgm2: float | None = Field(None, ge=0)
    engine_inertia_kgm2: float | None = Field(None, ge=0)
    cda_m2: float | None = Field(None, ge=0)
    rolling_resistance: float | None = Field(None, ge=0)
    rotating_mass_kg: float | None = Field(None, ge=0)
    air_density_kgpm3: float | None = Field(None, gt=0, validation_alias=AliasChoices("air_density_kgpm3",
                                                                                         "air_density"))
    nominal_total_mass_kg: float | None = Field(None, gt=0)
    engine_reference_torque_nm: float | None = Field(None, gt=0, description="J1939 EC1 SPN 544, when the bus "
                                                     "does not send it")
    retarder_reference_torque_nm: float | None = Field(None, gt=0, description="J1939 RC SPN 556 (driveline)")
    engine_brake_reference_torque_nm: float | None = Field(None, gt=0, description="J1939 RC of the engine brake")
    # terrain (Ward and Iagnemma)
    quarter_car: QuarterCarParams | None = None

    @model_validator(mode="after")
    def _curves(self):
        for name in ("spring_front_curve", "spring_rear_curve"):
            curve = getattr(self, name)
            if curve is None:
                continue
            if len(curve) < 3 or len(curve) > 1000:
                raise ValueError(f"{name}: needs 3 to 1000 [deflection_m, force_n] points, got {len(curve)}")
            c = [p[0] for p in curve]
            f = [p[1] for p in curve]
            if not all(math.isfinite(x) and abs(x) < 1e9 for x in c + f):
                raise ValueError(f"{name}: every deflection and force must be a finite number")
            if any(b <= a for a, b in zip(c, c[1:])) or any(b <= a for a, b in zip(f, f[1:])):
                raise ValueError(f"{name}: deflection and force must both increase from point to point")
        return self

    @model_validator(mode="before")
    @classmethod
    def _resolve_preset(cls, raw: Any) -> Any:
        if not isinstance(raw, dict) or not raw.get("preset"):
            return raw
        name = raw["preset"]
        if name not in VEHICLE_PRESETS:
            raise ValueError(f"preset: unknown '{name}'{closest_key(name, VEHICLE_PRESETS)} "
                             f"(known: {', '.join(VEHICLE_PRESETS)})")
        return {**VEHICLE_PRESETS[name], **raw}

    def ride_geometry(self, sprung_kg: float | None = None) -> RideGeometry:
        """Wheel rates at the operating point: at ``sprung_kg`` (else the prior's mean) when the
        springs follow the load or a motion ratio is set (``models/springs.py``)."""
        need = ("spring_front_npm", "spring_rear_npm", "wheelbase_m", "cg_to_front_m")
        missing = [k for k in need if getattr(self, k) is None]
        if missing:
            raise ConfigError(f"vehicle: missing {', '.join(missing)} (or set vehicle.preset: "
                              f"{' | '.join(VEHICLE_PRESETS)})")
        kf, kr = self.spring_front_npm, self.spring_rear_npm
        if self.springs_follow_load or self.motion_ratio_front != 1 or self.motion_ratio_rear != 1:
            kf, kr = wheel_rates(*self.spring_laws(), self.operating_sprung_kg(sprung_kg), self.cg_to_front_m,
                                 self.wheelbase_m)
        return RideGeometry(kf, kr, self.cg_to_front_m, self.wheelbase_m, self.pitch_gyration_m, self.body_accel_x_m,
                            self.damping_front_share)

    def spring_laws(self) -> tuple[SpringLaw, SpringLaw]:
        def law(rate, rated, curve, ratio):
            return SpringLaw(rate, rated, self.spring_load_exponent if rated else 0.0,
                             tuple(map(tuple, curve)) if curve else None, ratio)

        return (law(self.spring_front_npm, self.spring_rated_load_front_n, self.spring_front_curve,
                    self.motion_ratio_front),
                law(self.spring_rear_npm, self.spring_rated_load_rear_n, self.spring_rear_curve,
                    self.motion_ratio_rear))

    @property
    def springs_follow_load(self) -> bool:
        """Whether the wheel rates depend on the sprung mass (a curve, or a rated load with an exponent)."""
        return any(law.load_dependent for law in self.spring_laws())

    def operating_sprung_kg(self, sprung_kg: float | None) -> float:
        return float(sprung_kg) if sprung_kg else self.ride_prior().mass_mean

    def rate_elasticity(self, sprung_kg: float) -> float:
        """``d ln k / d ln m`` of the heave rate at ``sprung_kg`` (``models/springs.py``)."""
        if not self.springs_follow_load:
            return 0.0
        return load_elasticity(*self.spring_laws(), sprung_kg, self.cg_to_front_m, self.wheelbase_m)

    def pitch_per_accel(self) -> float | None:
        """The body's quasi-static pitch per unit longitudinal acceleration [rad per m/s^2],
        nose up under acceleration: the pitch moment ``m_s h a`` over the pitch stiffness
        ``K = 2 (k_f l_f^2 + k_r l_r^2)`` of the wheel rates at the operating point, each in
        series with the tyre when ``quarter_car.tyre_npm`` is known (Gillespie, Fundamentals of
        Vehicle Dynamics, ch. 2, load transfer; anti-squat geometry neglected).  ``None``
        without ``cg_height_m`` or the spring rates and geometry; ``pitch_gradient_rad_per_mps2``
        when given (measured on the vehicle: anti-squat geometry makes the real one smaller)."""
        if self.pitch_gradient_rad_per_mps2 is not None:
            return float(self.pitch_gradient_rad_per_mps2)
        if self.cg_height_m is None or None in (self.spring_front_npm, self.spring_rear_npm, self.wheelbase_m,
                                                self.cg_to_front_m):
            return None
        if self.nominal_total_mass_kg and self.unsprung_mass_kg:
            sprung = self.nominal_total_mass_kg - self.unsprung_mass_kg
        else:
            sprung = self.ride_prior().mass_mean
        geo = self.ride_geometry(sprung)
        kf, kr = geo.spring_front_npm, geo.spring_rear_npm
        if self.quarter_car is not None:
            kt = self.quarter_car.tyre_npm
            kf, kr = kf * kt / (kf + kt), kr * kt / (kr + kt)
        lf = self.cg_to_front_m
        lr = self.wheelbase_m - lf
        pitch = float(sprung * self.cg_height_m / (2.0 * (kf * lf ** 2 + kr * lr ** 2)))
        if not pitch <= MAX_PITCH_PER_ACCEL:  # a car pitches 2-6 mrad per m/s^2
            raise ConfigError(f"vehicle: cg_height_m {self.cg_height_m:g} m with wheel rates {kf:.0f} / {kr:.0f} N/m "
                              f"and {lf:g} / {lr:g} m to the axles makes the body pitch {1e3 * pitch:.0f} mrad per "
                              f"m/s^2 (at most {1e3 * MAX_PITCH_PER_ACCEL:.0f}); check those values, or give "
                              "pitch_gradient_rad_per_mps2 as measured")
        return pitch

    def ride_prior(self) -> Prior:
        """The vehicle's prior (its own or its preset's), else one from what the config says:
        the nominal sprung mass (``nominal_total_mass_kg`` less ``unsprung_mass_kg``) and the
        springs (``models/base_excitation.py`` ``prior_for``)."""
        if self.prior is not None:
            return self.prior.prior()
        sprung = None
        if self.nominal_total_mass_kg and self.nominal_total_mass_kg > (self.unsprung_mass_kg or 0.0):
            sprung = self.nominal_total_mass_kg - (self.unsprung_mass_kg or 0.0)
        heave = None
        if None not in (self.spring_front_npm, self.spring_rear_npm, self.wheelbase_m, self.cg_to_front_m):
            heave = self.ride_geometry(sprung or DEFAULT_PRIOR.mass_mean).K
        return prior_for(sprung, heave)

    def params(self) -> dict:
        """The values set (preset and overrides) as a plain dict, for the powertrain and
        terrain builders; ``air_density`` under the force model's own name."""
        out = self.model_dump(exclude_none=True, exclude={"preset"})
        if "air_density_kgpm3" in out:
            out["air_density"] = out.pop("air_density_kgpm3")
        return out

