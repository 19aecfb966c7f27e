"""7-DOF full-car ride model: heave, pitch and roll of the body, four unsprung masses.

Coordinates (vertical positions up, deviations from static equilibrium): body heave ``z``
at the c.g., pitch ``theta`` (front up), roll ``phi`` (left up); corner ``i`` at ``x_i``
(+a front, -b rear) and ``y_i`` (+t/2 left, -t/2 right), so the body moves there by
``z_b,i = z + x_i theta + y_i phi``; suspension extension ``s_i = z_b,i - z_u,i``.

Forces on the body at corner i (the unsprung mass gets the opposite):

* progressive spring ``F_s = W_i - k_i s_i - k3_i s_i^3`` (``W_i`` the static corner load:
  ``F(c) = k c + k3 (c - c0)^3`` of the spring compression ``c = c0 - s``); with a load
  exponent ``n > 0`` (``Vehicle.spring_load_exponent``) the linear part is a spring whose rate
  grows with its load, ``dF/dc = k_r (F / F_r)^n`` (rate ``k_r`` at the rated load ``F_r``):
  ``F(c) = (A c)^(1/(1-n))``, ``A = (1-n) k_r / F_r^n``, compressed statically to
  ``c_s = W^(1-n) / A``, so its rate at the static load is ``k_r (W / F_r)^n``: a heavier load
  rides on a stiffer spring, as progressive coils and air springs do;
* asymmetric two-slope damper ``F_d = -f(v)``, ``v = ds_i/dt``: slope ``c_reb`` when
  extending (rebound, stiffer), ``c_comp`` when compressing, each dropping to
  ``ratio * c`` above the knee speed (blow-off);
* anti-roll bar per axle: ``F_L = -k_arb (s_L - s_R)``, ``F_R = +k_arb (s_L - s_R)``;

tyre ``F_t = k_t (c_t0 + r_i - z_u,i) + c_t (dr_i/dt - dz_u,i/dt)`` while positive, zero when
the wheel lifts off (``r_i``: road height under the contact patch, averaged over its length).

    m_s z''     = sum F_i - m_s g + ...(static loads cancel gravity)
    I_y theta'' = sum x_i F_i + m_s a_x h          (squat / dive)
    I_x phi''   = sum y_i F_i - m_s a_y h          (roll in turns)
    m_u z_u,i'' = F_t,i - F_i - m_u g

Integrated with semi-implicit (symplectic) Euler at the physics rate (1 kHz by default:
the wheel-hop mode near 11 Hz has omega dt < 0.1), which is the leapfrog scheme: positions at
the steps ``t_k``, velocities at the half steps (the code's ``dz`` at step k is ``v(t_k - dt/2)``).
The dampers and the tyre's damping need the velocity at ``t_k``, so they take the predictor
``v(t_k) ~ v_{k-1/2} + a_{k-1} dt/2`` (error O(dt^2)).  Taking the half-step velocity itself
delays every damping force by ``dt/2``, which acts on the body like a mass of ``-c dt/2``: the
recorded body acceleration then answered the recorded wheel accelerations as a car 1.2-1.5 %
lighter would (a linear car at 500 Hz-1 kHz, exact ML of the 4th-order model read -1.5 / -1.2 %
against +0.2 % on the model's own response to the same wheel accelerations;
``tests/test_simulator.py``).  Outputs are the accelerations an accelerometer would see (gravity
included: +g at rest) at ``t_k``, rates, deflections and tyre forces.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .vehicle import G, Vehicle


@dataclass
class RideResult:
    accel_body: np.ndarray  # m/s^2, specific force at the c.g. (gravity included)
    accel_wheel: np.ndarray  # (n, 4) FL FR RL RR, gravity included
    accel_body_corner: np.ndarray  # (n, 4) body vertical acceleration above each corner (+g)
    pitch_rate: np.ndarray
    roll_rate: np.ndarray
    heave: np.ndarray
    pitch: np.ndarray
    roll: np.ndarray
    extension: np.ndarray  # (n, 4) suspension extension from static
    tyre_force: np.ndarray  # (n, 4)
    lift_off: np.ndarray  # (n, 4) bool
    damper_power: np.ndarray  # W dissipated in dampers and tyres
    energy: np.ndarray  # J: kinetic + spring + tyre + gravity potential (relative to static)


def corner_geometry(v: Vehicle):
    a, b, t = v.cg_to_front_m, v.cg_to_rear_m, v.track_m
    x = [a, a, -b, -b]
    y = [t / 2, -t / 2, t / 2, -t / 2]
    return x, y


def static_loads(v: Vehicle) -> list[float]:
    """Sprung-mass load on each corner spring [N] (FL FR RL RR)."""
    L = v.wheelbase_m
    wf = v.sprung_mass_kg * G * v.cg_to_rear_m / L / 2
    wr = v.sprung_mass_kg * G * v.cg_to_front_m / L / 2
    return [wf, wf, wr, wr]


def simulate_ride(v: Vehicle, road: np.ndarray, road_rate: np.ndarray, fs_hz: float,
                  accel_x: np.ndarray | None = None, accel_y: np.ndarray | None = None,
                  initial: dict | None = None) -> RideResult:
    """Integrate the full car over road heights ``road`` (n, 4) [m] and their rates.

    ``accel_x``, ``accel_y``: the body's longitudinal / lateral acceleration [m/s^2] for load
    transfer (zero if omitted).  ``initial``: optional starting deviations, e.g.
    ``{"z": 0.05}`` for a free decay.
    """
    n = road.shape[0]
    dt = 1.0 / fs_hz
    ms = v.sprung_mass_kg
    iy = ms * v.pitch_gyration_m ** 2
    ix = ms * v.roll_gyration_m ** 2
    h = v.cg_height_m
    mu = [v.unsprung_front_kg, v.unsprung_front_kg, v.unsprung_rear_kg, v.unsprung_rear_kg]
    k = [v.spring_front_npm, v.spring_front_npm, v.spring_rear_npm, v.spring_rear_npm]
    k3 = [kk * v.spring_progression for kk in k]
    c_comp = [v.damper_front_comp, v.damper_front_comp, v.damper_rear_comp, v.damper_rear_comp]
    c_reb = [v.damper_front_reb, v.damper_front_reb, v.damper_rear_reb, v.damper_rear_reb]
    knee, ratio = v.damper_knee_mps, v.damper_high_ratio
    karb = [v.arb_front_npm, v.arb_rear_npm]
    kt, ct = v.tyre_stiffness_npm, v.tyre_damping_nspm
    x, y = corner_geometry(v)
    W = static_loads(v)
    n_exp = float(v.spring_load_exponent)
    if not 0.0 <= n_exp < 0.95:
        raise ValueError(f"spring_load_exponent {n_exp} must be in [0, 0.95)")
    rated = [v.spring_rated_load_front_n, v.spring_rated_load_front_n, v.spring_rated_load_rear_n,
             v.spring_rated_load_rear_n]
    if n_exp > 0.0:  # the power-law spring: A_i, its static compression, and its rate at the static load
        f_r = [rated[i] or W[i] for i in range(4)]
        A = [(1 - n_exp) * k[i] / f_r[i] ** n_exp for i in range(4)]
        c_s = [W[i] ** (1 - n_exp) / A[i] for i in range(4)]
        k = [k[i] * (W[i] / f_r[i]) ** n_exp for i in range(4)]
        k3 = [kk * v.spring_progression for kk in k]
    e_pow = 1.0 / (1.0 - n_exp)
    ct0 = [(W[i] + mu[i] * G) / kt for i in range(4)]
    ax = np.zeros(n) if accel_x is None else np.asarray(accel_x, float)
    ay = np.zeros(n) if accel_y is None else np.asarray(accel_y, float)
    init = initial or {}

    z, th, ph = init.get("z", 0.0), init.get("theta", 0.0), init.get("phi", 0.0)
    dz = dth = dph = 0.0
    zu = list(init.get("zu", [0.0] * 4))
    dzu = [0.0] * 4

    out_ab = np.empty(n)
    out_aw = np.empty((n, 4))
    out_abc = np.empty((n, 4))
    out_q = np.empty(n)
    out_p = np.empty(n)
    out_z = np.empty(n)
    out_th = np.empty(n)
    out_ph = np.empty(n)
    out_s = np.empty((n, 4))
    out_ft = np.empty((n, 4))
    out_lift = np.zeros((n, 4), bool)
    out_pw = np.empty(n)
    out_e = np.empty(n)
    roads = road.tolist()
    rates = road_rate.tolist()
    axl = ax.tolist()
    ayl = ay.tolist()
    fb = [0.0] * 4
    ft = [0.0] * 4
    s = [0.0] * 4
    sd = [0.0] * 4
    half = 0.5 * dt
    ddz = ddth = ddph = 0.0  # the previous step's accelerations: the velocity predictor's
    ddzu_prev = [0.0] * 4

    for step in range(n):
        r = roads[step]
        rr = rates[step]
        power = 0.0
        # velocities at t_k (module docstring): the half-step ones plus half the last acceleration
        vz, vth, vph = dz + half * ddz, dth + half * ddth, dph + half * ddph
        for i in range(4):
            zb = z + x[i] * th + y[i] * ph
            dzb = vz + x[i] * vth + y[i] * vph
            vu = dzu[i] + half * ddzu_prev[i]
            si = zb - zu[i]
            vi = dzb - vu
            s[i] = si
            sd[i] = vi
            if vi >= 0.0:
                c = c_reb[i]
            else:
                c = c_comp[i]
            av = vi if vi >= 0.0 else -vi
            if av <= knee:
                fd = c * vi
            else:
                fd = c * (knee + ratio * (av - knee)) * (1.0 if vi >= 0.0 else -1.0)
            if n_exp > 0.0:
                cc = c_s[i] - si
                fb[i] = (A[i] * cc) ** e_pow if cc > 0.0 else 0.0
                fb[i] -= k3[i] * si * si * si + fd
            else:
                fb[i] = W[i] - k[i] * si - k3[i] * si * si * si - fd
            power += fd * vi
            comp = ct0[i] + r[i] - zu[i]
            if comp > 0.0:
                f = kt * comp + ct * (rr[i] - vu)
                if f < 0.0:
                    f = 0.0
                power += ct * (rr[i] - vu) ** 2 if f > 0.0 else 0.0
            else:
                f = 0.0
                out_lift[step, i] = True
            ft[i] = f
        # anti-roll bars (front: corners 0,1; rear: 2,3)
        for axle in (0, 1):
            li, ri = 2 * axle, 2 * axle + 1
            farb = karb[axle] * (s[li] - s[ri])
            fb[li] -= farb
            fb[ri] += farb
        fsum = fb[0] + fb[1] + fb[2] + fb[3]
        ddz = (fsum - ms * G) / ms
        ddth = (x[0] * fb[0] + x[1] * fb[1] + x[2] * fb[2] + x[3] * fb[3] + ms * axl[step] * h) / iy
        ddph = (y[0] * fb[0] + y[1] * fb[1] + y[2] * fb[2] + y[3] * fb[3] - ms * ayl[step] * h) / ix
        aw = out_aw[step]
        abc = out_abc[step]
        for i in range(4):
            ddzu = (ft[i] - fb[i] - mu[i] * G) / mu[i]
            ddzu_prev[i] = ddzu
            aw[i] = ddzu + G
            abc[i] = ddz + x[i] * ddth + y[i] * ddph + G
            dzu[i] += ddzu * dt
            zu[i] += dzu[i] * dt
        out_ab[step] = ddz + G
        out_q[step] = dth + half * ddth  # the gyro's rates at t_k (the half-step ones kicked on)
        out_p[step] = dph + half * ddph
        out_z[step] = z
        out_th[step] = th
        out_ph[step] = ph
        out_s[step] = s
        out_ft[step] = ft
        out_pw[step] = power
        # mechanical energy relative to static equilibrium, all tyres in contact (the static
        # loads' work cancels gravity exactly): kinetic + springs + tyres + anti-roll bars
        e = 0.5 * ms * dz * dz + 0.5 * iy * dth * dth + 0.5 * ix * dph * dph
        for i in range(4):
            rel = r[i] - zu[i]
            if n_exp > 0.0:  # W s - integral of F over the extension s
                a_i = A[i]
                cc = max(c_s[i] - s[i], 0.0)
                spring = W[i] * s[i] - ((a_i * c_s[i]) ** (e_pow + 1) - (a_i * cc) ** (e_pow + 1)) / (a_i * (e_pow + 1))
            else:
                spring = 0.5 * k[i] * s[i] * s[i]
            e += 0.5 * mu[i] * dzu[i] * dzu[i] + spring + 0.25 * k3[i] * s[i] ** 4 + 0.5 * kt * rel * rel
        e += 0.5 * karb[0] * (s[0] - s[1]) ** 2 + 0.5 * karb[1] * (s[2] - s[3]) ** 2
        out_e[step] = e
        dz += ddz * dt
        dth += ddth * dt
        dph += ddph * dt
        z += dz * dt
        th += dth * dt
        ph += dph * dt

    return RideResult(out_ab, out_aw, out_abc, out_q, out_p, out_z, out_th, out_ph, out_s, out_ft, out_lift,
                      out_pw, out_e)
