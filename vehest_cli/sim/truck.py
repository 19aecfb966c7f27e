"""A heavy truck for the simulator: a 4x2 tractor with a 3-axle semitrailer on J1939.

This is the truck the estimators are tested on, so it holds what a real one has and the
estimator's force model does not (``longitudinal/force_model.py`` knows a constant rolling
resistance, a constant CdA in still air, a constant driveline efficiency and the bus's
percent torques taken at their word):

* **Torque map error**: the engine's true net torque is the ECU's belief times
  ``1 + e(rpm, load)``, ``e = b + 0.03 (load - 0.5) - 0.02 ((rpm - 1200) / 600)^2`` with a
  per-truck bias ``b ~ N(0, 0.015)``; percent torques are sent in whole percent.
* **Friction**: the bus sends the friction map (EEC3); the true friction is higher while the
  oil is cold, ``x (1 + 0.15 exp(-t / 900 s))``.
* **Driveline losses** as torques, not a constant efficiency: ``T_loss = 20 N m + 1.5 %``
  of the gearbox input torque (half that in direct drive, 12th gear), plus an axle loss of
  1.5 % of the output torque, opposing the power flow.
* **Rolling resistance** rising with speed and falling as the tyres warm up:
  ``C_rr = C0 (1 + 0.006 v) (1 + 0.25 exp(-t / 1200 s))``.
* **Wind**: a per-trip mean (head and cross components, sd 3 m/s) and gusts (an
  Ornstein-Uhlenbeck process, sd 1.5 m/s, 10 s); drag on the air speed, with the trailer's
  CdA (box, curtain or tanker: 0.95 to 1.1 x) rising with the yaw angle, ``x (1 + 2 psi^2)``.
* **Air density** of the day (1.15 to 1.30 kg/m^3), **fuel burn** (42 % efficient, so
  about 30 kg per hour of motorway), **tyre radius** off the nominal by up to 1.5 %
  (the bus's speed is computed with the nominal radius).
* **Payload changes** at a stop (loading or unloading), recorded in the truth.

Driving: a PI speed controller on the route's target speeds (motorway 80-85 km/h, rural
60-70, urban 30-50 with stops), braking first with the engine brake, then the driveline
retarder, then the service brakes; a 12-speed AMT shifting at 1,450 / 950 rpm with 0.7 s of
torque interruption.  The grade profile is smooth and random, up to 6 %.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

G = 9.80665


@dataclass(frozen=True)
class Truck:
    """The simulator's truck (true values; the estimator's preset is ``vehicles.py``'s)."""

    curb_kg: float = 15_000.0
    wheel_radius_m: float = 0.50  # nominal (what the ECUs compute speed with)
    gear_ratios: tuple[float, ...] = (16.69, 12.92, 9.93, 7.67, 5.90, 4.57, 3.66, 2.83, 2.17, 1.68, 1.29, 1.00)
    final_drive: float = 2.64
    engine_reference_torque_nm: float = 2600.0
    idle_rpm: float = 600.0
    max_rpm: float = 1900.0
    engine_inertia_kgm2: float = 3.9
    wheel_inertia_kgm2: float = 200.0
    cda_m2: float = 5.9
    rolling_resistance: float = 0.0055
    retarder_reference_torque_nm: float = 3500.0  # at the gearbox output
    engine_brake_reference_torque_nm: float = 2600.0
    shift_s: float = 0.7

    def full_load_nm(self, rpm: float) -> float:
        """2,600 N m from 1,000 to 1,400 rpm, 1,800 at idle, 2,100 at 1,900 rpm."""
        if rpm < 1000:
            return 1800.0 + 800.0 * max(0.0, rpm - self.idle_rpm) / (1000 - self.idle_rpm)
        if rpm <= 1400:
            return 2600.0
        return 2600.0 - 500.0 * min(1.0, (rpm - 1400) / 500)

    def friction_map_nm(self, rpm: float) -> float:
        """The friction the ECU assumes (sent in EEC3): 5 % of reference at idle, 9 % at 1,900."""
        return self.engine_reference_torque_nm * (0.05 + 0.04 * max(0.0, rpm - self.idle_rpm) / (self.max_rpm - self.idle_rpm))


@dataclass
class TruckTrip:
    """One trip: route segments ``(kind, length_m, speed_kmh)``, stops ``(at_m, s, payload_change_kg)``,
    grade points ``(x_m, percent)``, and the day's conditions."""

    gross_kg: float
    segments: list[tuple[str, float, float]]
    stops: list[tuple[float, float, float]]
    grade: list[tuple[float, float]]
    wind_head_mps: float = 0.0
    wind_cross_mps: float = 0.0
    air_density: float = 1.2
    trailer_cda_factor: float = 1.0
    radius_error: float = 0.0
    torque_bias: float = 0.0
    reports_weight: bool = False
    has_imu: bool = True
    seed: int = 0

    @classmethod
    def random(cls, seed: int, minutes: float | None = None, change_payload: bool | None = None,
               gross_kg: float | None = None, truck_seed: int | None = None) -> "TruckTrip":
        """A trip of 20-60 minutes of mixed motorway, rural and urban driving, gross mass from
        15 to 44 t, and (a third of the time) a payload change at a stop.  ``truck_seed``: the
        truck's own errors (torque-map bias, tyre radius) from this seed, the same on all its
        trips (default: drawn for each trip, a fleet of trucks)."""
        rng = np.random.default_rng(seed)
        own = np.random.default_rng(10_000 + truck_seed) if truck_seed is not None else None
        minutes = minutes if minutes is not None else float(rng.uniform(20, 60))
        gross = gross_kg if gross_kg is not None else float(rng.uniform(15_000, 44_000))
        change = bool(rng.random() < 1 / 3) if change_payload is None else change_payload
        segs, x, t = [], 0.0, 0.0
        stops = []
        kinds = [("motorway", (80, 85)), ("rural", (60, 70)), ("urban", (30, 50))]
        while t < minutes * 60:
            kind, (lo, hi) = kinds[int(rng.choice(3, p=[0.5, 0.3, 0.2]))]
            speed = float(rng.uniform(lo, hi))
            length = float(rng.uniform(3000, 12000) if kind != "urban" else rng.uniform(1000, 3000))
            segs.append((kind, length, speed))
            if kind == "urban":
                for at in np.sort(rng.uniform(x + 200, x + length - 200, int(rng.integers(1, 4)))):
                    stops.append((float(at), float(rng.uniform(10, 40)), 0.0))
            x += length
            t += length / (speed / 3.6) * 1.1
        if change:
            at = float(rng.uniform(0.35, 0.65) * x)
            delta = float(rng.uniform(2000, 15000)) * (1 if rng.random() < 0.5 else -1)
            delta = float(np.clip(delta, 15_000 - gross, 44_000 - gross)) if abs(delta) >= 2000 else delta
            if abs(delta) < 2000:  # no room either way: unload to the curb or load to the limit
                delta = 15_000 - gross if gross - 15_000 > 44_000 - gross else 44_000 - gross
            stops.append((at, 180.0, delta))
            stops.sort()
        # smooth random grade, up to 6 %: knots every 300-1200 m
        pts, gx, g = [(0.0, 0.0)], 0.0, 0.0
        while gx < x:
            gx += float(rng.uniform(300, 1200))
            g = float(np.clip(0.6 * g + rng.normal(0, 2.5), -6, 6))
            pts.append((gx, g))
        return cls(gross_kg=gross, segments=segs, stops=stops, grade=pts,
                   wind_head_mps=float(rng.normal(0, 3)), wind_cross_mps=float(rng.normal(0, 3)),
                   air_density=float(rng.uniform(1.15, 1.30)), trailer_cda_factor=float(rng.uniform(0.95, 1.10)),
                   radius_error=float(rng.uniform(-0.015, 0.015)), torque_bias=float(rng.normal(0, 0.015)),
                   reports_weight=bool(rng.random() < 0.5), has_imu=True, seed=seed)._of_truck(own)

    def _of_truck(self, own) -> "TruckTrip":
        if own is not None:
            self.radius_error = float(own.uniform(-0.015, 0.015))
            self.torque_bias = float(own.normal(0, 0.015))
        return self

    @property
    def length_m(self) -> float:
        return sum(s[1] for s in self.segments)


@dataclass
class TruckRun:
    """The simulated trip at ``fs_hz``: true states and what the ECUs believe and send."""

    fs_hz: float
    t: np.ndarray
    x: np.ndarray
    v: np.ndarray  # true speed
    a: np.ndarray
    grade: np.ndarray  # rad
    altitude: np.ndarray  # m
    mass: np.ndarray  # kg, true (fuel burn, payload changes)
    gear: np.ndarray  # 0 while shifting or standing in neutral
    rpm: np.ndarray
    shifting: np.ndarray
    brake: np.ndarray  # service brake on (0/1)
    ecu_torque_pct: np.ndarray  # actual (indicated) percent torque the ECU sends
    friction_pct: np.ndarray
    driver_demand_pct: np.ndarray
    engine_brake_pct: np.ndarray  # <= 0
    retarder_pct: np.ndarray  # <= 0
    wheel_force_n: np.ndarray  # true tractive force at the tyres (drive + retarder, no service brake)
    truth: dict = field(default_factory=dict)


def simulate_truck(trip: TruckTrip, truck: Truck = Truck(), fs_hz: float = 20.0, max_s: float = 4 * 3600.0) -> TruckRun:
    """Drive ``trip``: see the module docstring for what the force model holds."""
    rng = np.random.default_rng(trip.seed + 1000)
    dt = 1.0 / fs_hz
    r_true = truck.wheel_radius_m * (1 + trip.radius_error)
    bounds = np.cumsum([0.0] + [s[1] for s in trip.segments])
    speeds = np.array([s[2] / 3.6 for s in trip.segments])
    gx, gp = zip(*trip.grade)
    gx, gp = np.asarray(gx), np.asarray(gp)
    length = float(bounds[-1])
    stops = sorted(trip.stops) + [(length, 0.0, 0.0)]
    ratios = truck.gear_ratios
    ref = truck.engine_reference_torque_nm
    cda = truck.cda_m2 * trip.trailer_cda_factor
    mass = float(trip.gross_kg)
    x = v = 0.0
    gear, shift_left, integ, stop_i, waiting = 1, 0.0, 0.0, 0, 0.0
    gust_h = gust_c = 0.0
    changes = []
    rows = []
    t = 0.0
    while t < max_s:
        i = int(np.clip(np.searchsorted(bounds, x, side="right") - 1, 0, len(speeds) - 1))
        vt = float(speeds[i])
        for ahead in (50.0, 150.0, 300.0):  # slow down in time for a lower limit ahead
            j = int(np.clip(np.searchsorted(bounds, x + ahead, side="right") - 1, 0, len(speeds) - 1))
            vt = min(vt, float(np.sqrt(speeds[j] ** 2 + 2 * 0.6 * ahead)))
        at_m, dur, delta = stops[stop_i]
        dist = at_m - x
        vt = min(vt, float(np.sqrt(max(0.0, 2 * 0.8 * max(dist - 2.0, 0.0)))))
        if dist < 3.0 and v < 0.2:
            if stop_i == len(stops) - 1:
                break
            waiting += dt
            vt = 0.0
            if waiting >= dur:
                if delta:
                    mass += delta
                    changes.append({"t_s": float(t), "x_m": float(x), "change_kg": float(delta), "mass_after_kg": float(mass)})
                stop_i += 1
                waiting = 0.0
        err = vt - v
        integ = float(np.clip(integ + err * dt, -4.0, 4.0))
        a_des = float(np.clip(0.35 * err + 0.03 * integ, -1.5, 0.8))
        alpha = float(np.arctan(np.interp(x, gx, gp) / 100.0))
        gust_h += -gust_h * dt / 10.0 + 1.5 * np.sqrt(2 * dt / 10.0) * rng.normal()
        gust_c += -gust_c * dt / 10.0 + 1.5 * np.sqrt(2 * dt / 10.0) * rng.normal()
        v_air = v + trip.wind_head_mps + gust_h
        psi = np.arctan2(trip.wind_cross_mps + gust_c, max(v_air, 0.5))
        f_aero = 0.5 * trip.air_density * cda * (1 + 2.0 * psi ** 2) * v_air * abs(v_air) * (v > 0.05)
        crr = truck.rolling_resistance * (1 + 0.006 * v) * (1 + 0.25 * np.exp(-t / 1200.0))
        f_res = f_aero + crr * mass * G * np.cos(alpha) * (v > 0.05) + mass * G * np.sin(alpha)
        ig = ratios[gear - 1] * truck.final_drive
        m_eff = mass + truck.wheel_inertia_kgm2 / r_true ** 2 + truck.engine_inertia_kgm2 * ig ** 2 / r_true ** 2
        f_need = m_eff * a_des + f_res
        # AMT
        rpm_w = v / r_true * ig * 30 / np.pi
        start_gear = 1 if mass > 25_000 else 2
        if shift_left <= 0 and rpm_w > truck.idle_rpm:
            if rpm_w > 1450 and gear < len(ratios) and rpm_w * ratios[gear] / ratios[gear - 1] > 1000:
                gear, shift_left = gear + 1, truck.shift_s
            elif rpm_w < 950 and gear > start_gear:
                gear, shift_left = gear - 1, truck.shift_s
        elif shift_left <= 0 and v / r_true * ratios[start_gear - 1] * truck.final_drive * 30 / np.pi < truck.idle_rpm:
            gear = start_gear  # pulling away or stopping: the clutch slips in the start gear
        shifting = shift_left > 0
        shift_left = max(0.0, shift_left - dt)
        ig = ratios[gear - 1] * truck.final_drive
        rpm = max(truck.idle_rpm, min(truck.max_rpm, v / r_true * ig * 30 / np.pi))
        direct = ratios[gear - 1] == 1.0
        cold = 1 + 0.15 * np.exp(-t / 900.0)
        friction_true = truck.friction_map_nm(rpm) * cold
        te = eb = ret = f_brake = 0.0
        u = 0.0
        if not shifting:
            # torque at the flywheel that gives f_need, through the driveline losses
            t_out = f_need * r_true / truck.final_drive
            if t_out >= 0:
                t_in = (t_out / 0.985 / ratios[gear - 1] + 20.0) / (1 - (0.0075 if direct else 0.015))
                te = min(t_in, truck.full_load_nm(rpm))
            else:  # overrun: the engine drags, then the engine brake, then the retarder, then the brakes
                drag = -friction_true * 0.4
                t_in_need = t_out * 0.985 / ratios[gear - 1] * (1 - (0.0075 if direct else 0.015)) + 20.0
                te = max(t_in_need, drag)
                if t_in_need < drag:
                    eb = max(t_in_need - drag, -0.7 * truck.engine_brake_reference_torque_nm * rpm / truck.max_rpm)
                    rest = (t_in_need - drag - eb) * ratios[gear - 1]
                    ret_max = truck.retarder_reference_torque_nm * min(1.0, (rpm / ratios[gear - 1]) / 1000.0)
                    ret = max(rest, -ret_max) if v > 4.0 else 0.0
        # forces at the tyres from the flywheel torque through the true losses
        t_fly = te + eb
        if t_fly >= 0:
            t_gb_out = max(0.0, t_fly * (1 - (0.0075 if direct else 0.015)) - 20.0) * ratios[gear - 1]
        else:
            t_gb_out = (t_fly - 20.0) * ratios[gear - 1] / (1 - (0.0075 if direct else 0.015))
        t_axle_in = t_gb_out + ret
        t_wheel = t_axle_in * truck.final_drive * (0.985 if t_axle_in >= 0 else 1 / 0.985)
        f_drive = 0.0 if shifting else t_wheel / r_true
        if f_drive - f_need > 50.0 or (vt == 0.0 and v < 1.0):
            f_brake = max(0.0, f_drive - f_need)
            if vt == 0.0 and v < 1.0:
                f_brake = max(f_brake, 0.2 * mass * G if v > 0 else 0.0)
        acc = (f_drive - f_brake - f_res) / m_eff
        if v <= 0.0 and acc < 0:
            acc = 0.0
        # what the ECUs believe and send
        load = te / max(truck.full_load_nm(rpm), 1.0)
        e = trip.torque_bias + 0.03 * (load - 0.5) - 0.02 * ((rpm - 1200) / 600) ** 2
        te_ecu = te / (1 + e)  # the ECU's belief of the net torque
        ecu_pct = 100 * (te_ecu + truck.friction_map_nm(rpm)) / ref if not shifting else \
            100 * truck.friction_map_nm(rpm) / ref * 0.6
        u = float(np.clip(load, 0, 1))
        p_eng = max(0.0, te) * rpm * np.pi / 30
        mass -= (p_eng / (0.42 * 43e6) + 0.0003) * dt
        rows.append((t, x, v, acc, alpha, mass, 0 if shifting else gear, rpm, float(shifting),
                     1.0 if f_brake > 500.0 else 0.0, ecu_pct, 100 * truck.friction_map_nm(rpm) / ref, 100 * u,
                     100 * eb / truck.engine_brake_reference_torque_nm, 100 * ret / truck.retarder_reference_torque_nm,
                     f_drive))
        v = max(0.0, v + acc * dt)
        x += v * dt
        t += dt
    a = np.asarray(rows)
    xs = a[:, 1]
    # altitude: the integral of the grade along the path
    alt = 300.0 + np.concatenate([[0.0], np.cumsum(np.diff(xs) * np.tan(a[:-1, 4]))])
    truth = {"gross_kg_start": float(trip.gross_kg), "payload_changes": changes, "seed": trip.seed,
             "mass_mean_kg": float(a[:, 5].mean()), "wind_head_mps": trip.wind_head_mps,
             "wind_cross_mps": trip.wind_cross_mps, "radius_error": trip.radius_error,
             "torque_bias": trip.torque_bias, "duration_s": float(a[-1, 0]), "length_m": float(xs[-1])}
    return TruckRun(fs_hz, a[:, 0], xs, a[:, 2], a[:, 3], a[:, 4], alt, a[:, 5], a[:, 6], a[:, 7], a[:, 8],
                    a[:, 9], a[:, 10], a[:, 11], a[:, 12], a[:, 13], a[:, 14], a[:, 15], truth)
