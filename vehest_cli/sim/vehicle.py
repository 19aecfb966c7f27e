"""Vehicle parameters for the trip simulator, with presets from the papers.

The simulator's vehicle is deliberately richer than any estimator's model: a 7-DOF full car
(heave, pitch, roll, four unsprung masses) with asymmetric two-slope dampers, progressive
springs, anti-roll bars and tyres that lift off, plus a powertrain.  Nothing here is shared
with ``vehest_cli.models`` (a simulator that shares the estimator's equations proves nothing).

Presets:

* ``altima``: the Nissan Altima of Pence et al. (spring rates 41,800 / 31,700 N/m per
  corner front / rear, wheelbase 2.59 m, c.g. 62 % of the wheelbase ahead of the rear axle,
  sprung mass 1296 kg, total 1460 kg).  Damping, tyre, inertia and powertrain values are
  typical mid-size sedan values (not from the paper).
* ``bmw325``: quarter-car values of Ward and Iagnemma's BMW 325is (m_s = 325 kg and
  m_us = 32.5 kg per corner, B_t = 50 N s/m); the paper lost K_s, K_t and B_s, so typical
  values are used (K_s 25 kN/m, K_t 200 kN/m, B_s 1.8 kN s/m).
* ``light_truck``: a loaded light commercial vehicle (typical values).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace

G = 9.80665


@dataclass(frozen=True)
class Vehicle:
    name: str
    sprung_mass_kg: float
    unsprung_front_kg: float  # per corner
    unsprung_rear_kg: float
    wheelbase_m: float
    cg_to_front_m: float  # a: c.g. behind the front axle
    track_m: float
    cg_height_m: float
    pitch_gyration_m: float  # I_y = m r_y^2
    roll_gyration_m: float
    spring_front_npm: float  # per corner
    spring_rear_npm: float
    spring_progression: float  # k3 / k [1/m^2]: F = k c + k3 (c - c0)^3
    damper_front_comp: float  # N s/m, low-speed slope, compression
    damper_front_reb: float  # rebound (stiffer)
    damper_rear_comp: float
    damper_rear_reb: float
    damper_knee_mps: float  # above this speed the slope drops (blow-off)
    damper_high_ratio: float  # high-speed slope / low-speed slope
    arb_front_npm: float  # anti-roll bar, N/m of left-right deflection difference
    arb_rear_npm: float
    tyre_stiffness_npm: float
    tyre_damping_nspm: float
    contact_patch_m: float
    wheel_radius_m: float
    # powertrain and resistance
    engine_max_torque_nm: float
    engine_peak_rpm: float
    idle_rpm: float
    redline_rpm: float
    gear_ratios: tuple[float, ...]
    final_drive: float
    driveline_efficiency: float
    wheel_inertia_kgm2: float  # all four wheels
    engine_inertia_kgm2: float
    cda_m2: float
    rolling_resistance: float
    steering_ratio: float
    max_brake_decel: float = 8.0
    # a spring whose rate grows with its load (progressive coil, air spring): the rates above
    # hold at the rated corner loads, and ``k(F) = k_rated (F / F_rated)^n`` (fullcar.py)
    spring_load_exponent: float = 0.0  # n: 0 linear coil, 0.2-0.5 progressive, near 1 an air spring
    spring_rated_load_front_n: float | None = None  # None: the static corner load (the rate holds as built)
    spring_rated_load_rear_n: float | None = None

    @property
    def cg_to_rear_m(self) -> float:
        return self.wheelbase_m - self.cg_to_front_m

    @property
    def unsprung_total_kg(self) -> float:
        return 2 * (self.unsprung_front_kg + self.unsprung_rear_kg)

    @property
    def total_mass_kg(self) -> float:
        return self.sprung_mass_kg + self.unsprung_total_kg

    def with_payload(self, payload_kg: float, payload_x_m: float = 0.0) -> "Vehicle":
        """Add a payload at ``payload_x_m`` ahead of the c.g. (negative: behind); the c.g. and
        pitch inertia move accordingly (payload as a point mass)."""
        if payload_kg == 0:
            return self
        m0, m1 = self.sprung_mass_kg, self.sprung_mass_kg + payload_kg
        shift = payload_kg * payload_x_m / m1  # c.g. moves forward by this much
        iy = m0 * self.pitch_gyration_m ** 2 + m0 * shift ** 2 + payload_kg * (payload_x_m - shift) ** 2
        return replace(self, sprung_mass_kg=m1, cg_to_front_m=self.cg_to_front_m - shift,
                       pitch_gyration_m=(iy / m1) ** 0.5)

    def as_dict(self) -> dict:
        d = asdict(self)
        if not self.spring_load_exponent:  # a linear spring: the truth keeps its old form
            for k in ("spring_load_exponent", "spring_rated_load_front_n", "spring_rated_load_rear_n"):
                d.pop(k)
        d.update(cg_to_rear_m=self.cg_to_rear_m, total_mass_kg=self.total_mass_kg,
                 unsprung_total_kg=self.unsprung_total_kg)
        return d


_ALTIMA = Vehicle(
    name="altima", sprung_mass_kg=1296.0, unsprung_front_kg=43.0, unsprung_rear_kg=39.0,
    wheelbase_m=2.59, cg_to_front_m=2.59 * 0.38, track_m=1.55, cg_height_m=0.55,
    pitch_gyration_m=1.2, roll_gyration_m=0.55, spring_front_npm=41_800.0, spring_rear_npm=31_700.0,
    spring_progression=40.0, damper_front_comp=2_400.0, damper_front_reb=3_800.0, damper_rear_comp=2_000.0,
    damper_rear_reb=3_200.0, damper_knee_mps=0.25, damper_high_ratio=0.45, arb_front_npm=18_000.0,
    arb_rear_npm=8_000.0, tyre_stiffness_npm=220_000.0, tyre_damping_nspm=150.0, contact_patch_m=0.16,
    wheel_radius_m=0.315, engine_max_torque_nm=245.0, engine_peak_rpm=4_000.0, idle_rpm=750.0,
    redline_rpm=6_200.0, gear_ratios=(3.58, 2.02, 1.35, 1.03, 0.81, 0.67), final_drive=3.91,
    driveline_efficiency=0.92, wheel_inertia_kgm2=4 * 1.1, engine_inertia_kgm2=0.18, cda_m2=0.68,
    rolling_resistance=0.011, steering_ratio=15.5)

PRESETS: dict[str, Vehicle] = {
    "altima": _ALTIMA,
    "bmw325": replace(
        _ALTIMA, name="bmw325", sprung_mass_kg=4 * 325.0, unsprung_front_kg=32.5, unsprung_rear_kg=32.5,
        wheelbase_m=2.57, cg_to_front_m=1.25, track_m=1.41, cg_height_m=0.5, spring_front_npm=25_000.0,
        spring_rear_npm=25_000.0, damper_front_comp=1_400.0, damper_front_reb=2_200.0, damper_rear_comp=1_400.0,
        damper_rear_reb=2_200.0, tyre_stiffness_npm=200_000.0, tyre_damping_nspm=50.0, wheel_radius_m=0.30,
        engine_max_torque_nm=230.0, gear_ratios=(3.83, 2.20, 1.40, 1.00, 0.81), final_drive=3.73),
    "light_truck": replace(
        _ALTIMA, name="light_truck", sprung_mass_kg=2_300.0, unsprung_front_kg=70.0, unsprung_rear_kg=95.0,
        wheelbase_m=3.45, cg_to_front_m=1.6, track_m=1.70, cg_height_m=0.85, pitch_gyration_m=1.5,
        roll_gyration_m=0.7, spring_front_npm=75_000.0, spring_rear_npm=110_000.0, spring_progression=60.0,
        damper_front_comp=4_500.0, damper_front_reb=7_000.0, damper_rear_comp=5_500.0, damper_rear_reb=8_500.0,
        arb_front_npm=30_000.0, arb_rear_npm=10_000.0, tyre_stiffness_npm=400_000.0, tyre_damping_nspm=300.0,
        contact_patch_m=0.2, wheel_radius_m=0.36, engine_max_torque_nm=400.0, engine_peak_rpm=2_500.0,
        redline_rpm=4_500.0, gear_ratios=(4.7, 2.6, 1.6, 1.15, 0.9, 0.75), final_drive=3.9,
        cda_m2=1.9, rolling_resistance=0.012, steering_ratio=18.0),
}


def preset(name: str, **overrides) -> Vehicle:
    """A preset vehicle with field overrides (``sprung_mass_kg=1150`` ...)."""
    if name not in PRESETS:
        raise KeyError(f"unknown vehicle preset '{name}' (known: {', '.join(PRESETS)})")
    return replace(PRESETS[name], **overrides) if overrides else PRESETS[name]


__all__ = ["Vehicle", "PRESETS", "preset", "G", "field"]
