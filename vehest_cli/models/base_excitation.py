"""Base-excitation ride models (Pence et al., sections 2 and 6; ALGORITHMS.md section 1).

The unsprung vertical accelerations are the input, so terrain, tyres and unsprung masses drop
out.  With per-corner spring rates ``k_f``, ``k_r`` (axle totals ``K_f = 2 k_f``,
``K_r = 2 k_r``, ``K = K_f + K_r``), the c.g. ``a`` behind the front axle and ``b`` ahead of
the rear (``L = a + b``):

    z_uf = (z_fl + z_fr)/2,  z_ur = (z_rl + z_rr)/2
    z_u  = (b z_uf + a z_ur)/L            th_u = (z_ur - z_uf)/L   (rear up positive)
    z = z_s - z_u,  th = theta - th_u       (body motion relative to the unsprung plane)

**2nd order** (pitch neglected), state ``x = [z, z']``, input ``u = z_u''``, output the c.g.
acceleration ``y = z_s''``::

    x1' = x2
    x2' = -(K/m) x1 - (C/m) x2 - u
    y   = -(K/m) x1 - (C/m) x2          Y/U = (C s + K) / (m s^2 + C s + K)

**4th order** (with pitch), state ``[z, z', th, th']``, inputs ``[z_u'', th_u'']``, the axle
dampings split like the stiffnesses (``C_f = C K_f/K``, ``C_r = C K_r/K``; Pence et al.'s
assumption) unless the vehicle's ``damping_front_share`` ``s`` gives the dampers' own split
(``C_f = s C``, ``C_r = (1 - s) C``), and the pitch inertia ``I_y = m r_y^2`` (configured
radius of gyration), so the unknowns stay ``m`` and ``C``.  The split matters: on a linear
full car whose dampers share 0.544 of the damping at the front against the springs' 0.569,
exact ML reads the mass 2.6 % low with the springs' split and within 0.2 % with the dampers'
(``tests/test_springs.py``; 4.3 and 1.5 % low before the simulator's dampers saw the velocity
at the step instead of half a step earlier, ``sim/fullcar.py``).  Front deflection ``z - a th``, rear ``z + b th``::

    F   = -K z - (K_r b - K_f a) th - C z' - (C_r b - C_f a) th'
    M_y = (K_f a - K_r b) z - (K_f a^2 + K_r b^2) th + (C_f a - C_r b) z' - (C_f a^2 + C_r b^2) th'
    z''  = F/m - z_u''        th'' = M_y/I_y - th_u''        y = F/m
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError


@dataclass(frozen=True)
class Prior:
    """Uniform prior of the sprung mass [kg] and damping [N s/m]: ``mean +- spread``.

    The one place the sprung estimators' default prior lives; a vehicle's ``prior:`` (its
    preset's, or the config's) replaces it.  The recursive estimators (RLS, RTLS, EKF, UKF)
    start from its means."""

    mass_mean: float = 1400.0
    mass_spread: float = 700.0  # half-width of the uniform prior
    damping_mean: float = 6000.0
    damping_spread: float = 5500.0

    def check(self) -> None:
        if self.mass_mean - self.mass_spread <= 0 or self.damping_mean - self.damping_spread <= 0:
            raise ConfigError("prior lower bounds must be > 0 (mass_mean_kg - mass_spread_kg and "
                              "damping_mean_nspm - damping_spread_nspm): the expanded PC system may be unstable")
        if self.mass_spread <= 0 or self.damping_spread <= 0:
            raise ConfigError("prior spreads must be > 0")


DEFAULT_PRIOR = Prior()
HEAVE_DAMPING_RATIOS = (0.1, 0.8)  # zeta = C / (2 sqrt(K m)): road vehicles' heave, 0.2-0.5 typical


def prior_for(sprung_kg: float | None = None, heave_rate_npm: float | None = None) -> Prior:
    """The prior of a vehicle whose config gives none: the nominal sprung mass +-50 % (else the
    default's mass range), and the damping that heave damping ratios ``HEAVE_DAMPING_RATIOS`` give
    on those springs over that mass range, ``C = 2 zeta sqrt(K m)`` with the total wheel rate
    ``K`` (else the default's damping range).  The default (1400 +- 700 kg, 500-11,500 N s/m) is a
    small car's: a sedan's four dampers already sum to about 11,000 N s/m and a light truck's to
    25,000, and a damping beyond the prior held the mass low (``docs/benchmarks.md``)."""
    m0 = float(sprung_kg) if sprung_kg and sprung_kg > 0 else DEFAULT_PRIOR.mass_mean
    spread = 0.5 * m0 if sprung_kg and sprung_kg > 0 else DEFAULT_PRIOR.mass_spread
    if not heave_rate_npm or heave_rate_npm <= 0:
        return Prior(m0, spread, DEFAULT_PRIOR.damping_mean, DEFAULT_PRIOR.damping_spread)
    lo = 2 * HEAVE_DAMPING_RATIOS[0] * (heave_rate_npm * (m0 - spread)) ** 0.5
    hi = 2 * HEAVE_DAMPING_RATIOS[1] * (heave_rate_npm * (m0 + spread)) ** 0.5
    return Prior(m0, spread, 0.5 * (lo + hi), 0.5 * (hi - lo))


@dataclass(frozen=True)
class RideGeometry:
    """What the estimator knows about the vehicle (spec-sheet values)."""

    spring_front_npm: float  # per corner
    spring_rear_npm: float
    cg_to_front_m: float  # a
    wheelbase_m: float
    pitch_gyration_m: float = 1.2
    body_accel_x_m: float = 0.0  # the body accelerometer this far ahead of the c.g. (4th order only)
    damping_front_share: float | None = None  # C_f / C (4th order only); None: the springs' K_f / K

    @property
    def front_damping_share(self) -> float:
        """``C_f / C``: the configured share, else the stiffnesses' ``K_f / K`` (the paper's split)."""
        return self.K_f / self.K if self.damping_front_share is None else self.damping_front_share

    @property
    def a(self) -> float:
        return self.cg_to_front_m

    @property
    def b(self) -> float:
        return self.wheelbase_m - self.cg_to_front_m

    @property
    def K_f(self) -> float:
        return 2 * self.spring_front_npm

    @property
    def K_r(self) -> float:
        return 2 * self.spring_rear_npm

    @property
    def K(self) -> float:
        return self.K_f + self.K_r


def unsprung_inputs(geo: RideGeometry, fl, fr, rl, rr) -> tuple[np.ndarray, np.ndarray]:
    """``(z_u'', th_u'')`` from the four unsprung accelerations (gravity already removed)."""
    uf = (np.asarray(fl) + np.asarray(fr)) / 2
    ur = (np.asarray(rl) + np.asarray(rr)) / 2
    L = geo.wheelbase_m
    return (geo.b * uf + geo.a * ur) / L, (ur - uf) / L


def second_order(geo: RideGeometry, m: float, c: float):
    """(A, B, C, D) of the 2nd-order model at mass ``m`` [kg] and damping ``c`` [N s/m]."""
    K = geo.K
    A = np.array([[0.0, 1.0], [-K / m, -c / m]])
    B = np.array([[0.0], [-1.0]])
    C = np.array([[-K / m, -c / m]])
    return A, B, C, np.zeros((1, 1))


def fourth_order(geo: RideGeometry, m: float, c: float):
    """(A, B, C, D) of the 4th-order model (states z, z', th, th'; inputs z_u'', th_u''); the
    output is the body acceleration where the accelerometer sits (``body_accel_x_m``)."""
    a, b, Kf, Kr, K = geo.a, geo.b, geo.K_f, geo.K_r, geo.K
    share = geo.front_damping_share
    Cf, Cr = c * share, c * (1.0 - share)
    iy = m * geo.pitch_gyration_m ** 2
    f = np.array([-K, -c, -(Kr * b - Kf * a), -(Cr * b - Cf * a)])  # F = f . [z, z', th, th']
    my = np.array([Kf * a - Kr * b, Cf * a - Cr * b, -(Kf * a * a + Kr * b * b), -(Cf * a * a + Cr * b * b)])
    A = np.zeros((4, 4))
    A[0, 1] = 1.0
    A[1] = f / m
    A[2, 3] = 1.0
    A[3] = my / iy
    B = np.array([[0.0, 0.0], [-1.0, 0.0], [0.0, 0.0], [0.0, -1.0]])
    # the body accelerometer at x ahead of the c.g. feels z'' - x th'' (th positive front down,
    # as th_u = (rear - front) / L): the absolute heave and pitch accelerations are F/m and M/I_y
    C = (f / m - geo.body_accel_x_m * my / iy)[None, :]
    return A, B, C, np.zeros((1, 2))


MODELS = {2: second_order, 4: fourth_order}
