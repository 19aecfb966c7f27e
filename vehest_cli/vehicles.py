"""Vehicle presets: what the estimators know of each vehicle (spec-sheet values; the simulator
keeps its own in ``sim/vehicle.py``), and the merge of a preset with ``vehicle:`` overrides.

Ride (Pence et al.): spring rates per corner, wheelbase, c.g. position, pitch radius of
gyration, unsprung mass, sprung-mass and damping priors.  Powertrain (Randon et al.): wheel
radius, gear ratios, final drive, driveline efficiency, wheel and engine inertia, CdA,
rolling resistance, nominal total mass (for plausibility checks).  Terrain (Ward and
Iagnemma): the quarter car of one corner.
"""

from __future__ import annotations

from .config import Config
from .errors import ConfigError

_SEDAN_POWERTRAIN = {"wheel_radius_m": 0.315, "gear_ratios": [3.58, 2.02, 1.35, 1.03, 0.81, 0.67],
                     "final_drive": 3.91, "driveline_efficiency": 0.92, "wheel_inertia_kgm2": 4.4,
                     "engine_inertia_kgm2": 0.18, "cda_m2": 0.68, "rolling_resistance": 0.011}

VEHICLE_PRESETS = {
    "altima": {"spring_front_npm": 41_800.0, "spring_rear_npm": 31_700.0, "wheelbase_m": 2.59,
               "cg_to_front_m": 2.59 * 0.38, "pitch_gyration_m": 1.2, "unsprung_mass_kg": 164.0,
               "prior": {"mass_mean": 1400.0, "mass_spread": 700.0, "damping_mean": 8000.0, "damping_spread": 7500.0},
               **_SEDAN_POWERTRAIN, "nominal_total_mass_kg": 1460.0,
               "quarter_car": {"sprung_kg": 324.0, "unsprung_kg": 41.0, "spring_npm": 36_750.0,
                               "damper_nspm": 2_850.0, "tyre_npm": 220_000.0, "tyre_damping_nspm": 150.0}},
    "bmw325": {"spring_front_npm": 25_000.0, "spring_rear_npm": 25_000.0, "wheelbase_m": 2.57,
               "cg_to_front_m": 1.25, "pitch_gyration_m": 1.2, "unsprung_mass_kg": 130.0,
               "prior": {"mass_mean": 1300.0, "mass_spread": 650.0, "damping_mean": 5000.0, "damping_spread": 4500.0},
               **_SEDAN_POWERTRAIN, "wheel_radius_m": 0.30, "gear_ratios": [3.83, 2.20, 1.40, 1.00, 0.81],
               "final_drive": 3.73, "nominal_total_mass_kg": 1430.0,
               # Ward and Iagnemma's m_s, m_us, B_t; the paper lost K_s, K_t, B_s (typical values)
               "quarter_car": {"sprung_kg": 325.0, "unsprung_kg": 32.5, "spring_npm": 25_000.0,
                               "damper_nspm": 1_800.0, "tyre_npm": 200_000.0, "tyre_damping_nspm": 50.0}},
    "light_truck": {"spring_front_npm": 75_000.0, "spring_rear_npm": 110_000.0, "wheelbase_m": 3.45,
                    "cg_to_front_m": 1.6, "pitch_gyration_m": 1.5, "unsprung_mass_kg": 330.0,
                    "prior": {"mass_mean": 2600.0, "mass_spread": 1300.0, "damping_mean": 12000.0,
                              "damping_spread": 11000.0},
                    **_SEDAN_POWERTRAIN, "wheel_radius_m": 0.36, "gear_ratios": [4.7, 2.6, 1.6, 1.15, 0.9, 0.75],
                    "final_drive": 3.9, "cda_m2": 1.9, "rolling_resistance": 0.012, "nominal_total_mass_kg": 2630.0,
                    "quarter_car": {"sprung_kg": 575.0, "unsprung_kg": 82.0, "spring_npm": 92_500.0,
                                    "damper_nspm": 6_400.0, "tyre_npm": 400_000.0, "tyre_damping_nspm": 300.0}},
}


def vehicle_params(cfg: Config) -> dict:
    """``vehicle:`` merged over its preset (``vehicle.preset``), unvalidated."""
    v = dict(cfg.vehicle)
    name = v.pop("preset", None)
    if name and name not in VEHICLE_PRESETS:
        raise ConfigError(f"vehicle.preset: unknown '{name}' (known: {', '.join(VEHICLE_PRESETS)})")
    base = dict(VEHICLE_PRESETS.get(name, {})) if name else {}
    base.update(v)
    return base
