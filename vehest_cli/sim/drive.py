"""Longitudinal and lateral motion: driver, powertrain, brakes, resistances, turns.

Newton along the path (grade ``alpha``), with the powertrain's rotating inertia::

    m_eff v' = F_drive - F_brake - 0.5 rho CdA v^2 - C_rr m g cos(alpha) - m g sin(alpha)
    m_eff = m + J_wheels / r^2 + J_engine (i_g i_f)^2 / r^2
    F_drive = eta i_g i_f T_e / r    (zero while the clutch is open during a shift)

Engine: ``T_e = u T_max(omega) - T_drag(omega)`` with a full-load curve peaking at
``engine_peak_rpm`` and engine braking when the throttle ``u`` is closed.  Gearbox: upshift
above 2,800 rpm (or redline under full load), downshift below 1,300 rpm, the clutch open for
0.35 s at each shift; below 1st-gear idle speed the clutch slips (launch).  Driver: a PI
speed controller on the target speed of the route (looking ahead by the braking distance
to slow down in time for lower targets and stops), acceleration limited to [-3.5, 2.2] m/s^2.
Turns: curvature ``kappa(x)`` ramps in and out; yaw rate ``v kappa``, lateral acceleration
``v^2 kappa``, steering-wheel angle ``ratio * atan(L kappa)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .vehicle import G, Vehicle

RHO_AIR = 1.2
SHIFT_S = 0.35


@dataclass
class DriveResult:
    t: np.ndarray
    x: np.ndarray  # distance [m]
    v: np.ndarray  # speed [m/s]
    a: np.ndarray  # dv/dt [m/s^2]
    grade: np.ndarray  # rad
    curvature: np.ndarray  # 1/m (left positive)
    gear: np.ndarray
    engine_rpm: np.ndarray
    engine_torque: np.ndarray  # N m, what the engine delivers
    wheel_torque: np.ndarray  # N m, total driving torque at the wheels
    brake: np.ndarray  # 0/1
    brake_force: np.ndarray  # N
    clutch: np.ndarray  # 0/1 (pressed/open)
    throttle: np.ndarray

    @property
    def yaw_rate(self) -> np.ndarray:
        return self.v * self.curvature


def full_load_torque(v: Vehicle, rpm: float) -> float:
    """Full-load curve: 70 % at idle, peak at ``engine_peak_rpm``, 80 % at redline."""
    lo, pk, hi = v.idle_rpm, v.engine_peak_rpm, v.redline_rpm
    if rpm <= pk:
        f = 0.7 + 0.3 * max(0.0, (rpm - lo)) / (pk - lo)
    else:
        f = 1.0 - 0.2 * min(1.0, (rpm - pk) / (hi - pk))
    return v.engine_max_torque_nm * min(1.0, f)


def profile_at(points: list[tuple[float, float]], x: np.ndarray) -> np.ndarray:
    """Piecewise-linear profile through ``(x, value)`` points (held beyond the ends)."""
    if not points:
        return np.zeros_like(x)
    xs, vs = zip(*sorted(points))
    return np.interp(x, xs, vs)


def curvature_at(turns: list[dict], x: np.ndarray, ramp_m: float = 15.0) -> np.ndarray:
    """Curvature of turns ``{at_m, length_m, radius_m, direction}`` with ramps in and out."""
    k = np.zeros_like(x)
    for tr in turns:
        sign = 1.0 if tr.get("direction", "left") == "left" else -1.0
        k0 = sign / tr["radius_m"]
        a, ln = tr["at_m"], tr["length_m"]
        up = np.clip((x - a) / ramp_m, 0, 1)
        down = np.clip((a + ln - x) / ramp_m, 0, 1)
        k += k0 * np.minimum(up, down)
    return k


def simulate_drive(v: Vehicle, target_speed, stops: list[dict], grade_pts: list[tuple[float, float]],
                   turns: list[dict], route_length_m: float, fs_hz: float = 100.0, max_s: float = 36_000.0,
                   rng=None) -> DriveResult:
    """Drive the route: ``target_speed(x) -> m/s``; stops ``{at_m, duration_s}``; grade points
    ``(x_m, percent)``.  Ends when the route is done (stopped at its end)."""
    dt = 1.0 / fs_hz
    m = v.total_mass_kg
    r = v.wheel_radius_m
    ratios = v.gear_ratios
    fd, eta = v.final_drive, v.driveline_efficiency
    stop_list = sorted(stops, key=lambda s: s["at_m"]) + [{"at_m": route_length_m, "duration_s": 0.0, "end": True}]
    x = vel = 0.0
    gear = 1
    shift_left = 0.0
    integ = 0.0
    stop_i = 0
    waiting = 0.0
    out = {k: [] for k in ("t", "x", "v", "a", "grade", "gear", "rpm", "te", "tw", "brake", "fb", "clutch", "u")}
    t = 0.0
    while t < max_s:
        nxt = stop_list[stop_i] if stop_i < len(stop_list) else None
        # target: the route's speed, but slow down for the next stop (comfortable 1.5 m/s^2)
        vt = float(target_speed(x))
        if nxt is not None:
            dist = nxt["at_m"] - x
            vt = min(vt, np.sqrt(max(0.0, 2 * 1.5 * max(dist - 1.0, 0.0))))
            if dist < 1.5 and vel < 0.3:
                if nxt.get("end"):
                    break
                waiting += dt
                vt = 0.0
                if waiting >= nxt["duration_s"]:
                    stop_i += 1
                    waiting = 0.0
        # look ahead for lower speed limits
        for ahead in (20.0, 40.0, 70.0):
            va = float(target_speed(x + ahead))
            vt = min(vt, np.sqrt(va * va + 2 * 1.8 * ahead))
        err = vt - vel
        integ = float(np.clip(integ + err * dt, -3.0, 3.0))
        a_des = float(np.clip(0.9 * err + 0.15 * integ, -3.5, 2.2))
        alpha = float(np.arctan(profile_at(grade_pts, np.array([x]))[0] / 100.0))
        f_res = 0.5 * RHO_AIR * v.cda_m2 * vel * vel + v.rolling_resistance * m * G * np.cos(alpha) * (vel > 0.01) \
            + m * G * np.sin(alpha)
        ig = ratios[gear - 1] * fd
        m_eff = m + v.wheel_inertia_kgm2 / r ** 2 + v.engine_inertia_kgm2 * ig ** 2 / r ** 2
        f_need = m_eff * a_des + f_res
        # gearbox
        rpm_wheel = vel / r * ig * 60 / (2 * np.pi)
        clutch = shift_left > 0
        if not clutch:
            if rpm_wheel > 2800 and gear < len(ratios) and a_des < 1.5 or rpm_wheel > v.redline_rpm * 0.95:
                if gear < len(ratios):
                    gear += 1
                    shift_left = SHIFT_S
                    clutch = True
            elif rpm_wheel < 1300 and gear > 1:
                gear -= 1
                shift_left = SHIFT_S
                clutch = True
        shift_left = max(0.0, shift_left - dt)
        ig = ratios[gear - 1] * fd
        rpm = max(v.idle_rpm, vel / r * ig * 60 / (2 * np.pi))
        launching = gear == 1 and vel / r * ig * 60 / (2 * np.pi) < v.idle_rpm
        t_max = full_load_torque(v, rpm)
        t_drag = 12.0 + 0.004 * rpm
        if clutch:
            te, f_drive, u = 0.0, 0.0, 0.0
        else:
            te_need = f_need * r / (ig * eta) + (0.0 if launching else 0.0)
            u = float(np.clip((te_need + t_drag) / t_max, 0.0, 1.0))
            te = u * t_max - t_drag
            if launching and te < 0:
                te = 0.0  # clutch slipping at launch: no engine braking
            f_drive = eta * ig * te / r
        f_brake = 0.0
        if f_need < f_drive - 1e-6 or (vt == 0.0 and vel < 0.5):
            f_brake = float(np.clip(f_drive - f_need, 0.0, v.max_brake_decel * m))
            if vt == 0.0 and vel < 0.5:
                f_brake = max(f_brake, 0.3 * m * G if vel > 0 else 0.0)
        acc = (f_drive - f_brake - f_res) / m_eff
        if vel <= 0.0 and acc < 0:  # standing: brakes or friction hold the car
            acc = 0.0
        out["t"].append(t)
        out["x"].append(x)
        out["v"].append(vel)
        out["a"].append(acc)
        out["grade"].append(alpha)
        out["gear"].append(gear)
        out["rpm"].append(rpm)
        out["te"].append(te)
        out["tw"].append(eta * ig * te if not clutch else 0.0)
        out["brake"].append(1.0 if f_brake > 50.0 else 0.0)
        out["fb"].append(f_brake)
        out["clutch"].append(1.0 if clutch else 0.0)
        out["u"].append(u)
        vel = max(0.0, vel + acc * dt)
        x += vel * dt
        t += dt
    arr = {k: np.asarray(v_) for k, v_ in out.items()}
    xs = arr["x"]
    return DriveResult(arr["t"], xs, arr["v"], arr["a"], arr["grade"], curvature_at(turns, xs), arr["gear"],
                       arr["rpm"], arr["te"], arr["tw"], arr["brake"], arr["fb"], arr["clutch"], arr["u"])
