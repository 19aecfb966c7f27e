"""Spring rates at the operating point (issue 17): the ride models need the wheel rate under the
load the vehicle carries now, and the base-excitation response depends only on ``k/m`` and
``c/m`` (Pence et al.'s model), so a mass estimate is only as right as that rate.

A datasheet gives a spring one of two ways:

* a rate ``k_r`` at a stated load ``F_r`` and a progression: ``dF/dc = k_r (F / F_r)^n``, so the
  rate at a corner load ``F`` is ``k(F) = k_r (F / F_r)^n`` (``n = 0`` a linear coil; 0.2-0.5
  progressive coils; ``n -> 1`` an air spring, whose natural frequency does not change with
  the load);
* a force-deflection table ``[(c_j, F_j)]``: the rate at ``F`` is the slope of a monotone
  (PCHIP) interpolant of the table where it reaches ``F``.

Spring to wheel: with the motion ratio ``r`` (spring travel per wheel travel) the spring
carries ``F_wheel / r`` and the wheel rate is ``r^2 k``.

Self-consistency: the estimator's mass fixes the corner loads, the loads fix the rates; and the
estimate scales with the rate, ``m ∝ k(m)`` at a fixed ``k/m``, so with the load elasticity
``e = d ln k / d ln m`` a relative rate error ``delta`` becomes a mass error
``delta / (1 - e)`` (:func:`amplification`): an air spring (``e -> 1``) cannot be weighed by
its ride at all.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

G0 = 9.80665  # channels.G0's value: models/ sits below channels in the layers (.ci/check_imports.py)


@dataclass(frozen=True)
class SpringLaw:
    """One axle's spring as the config gives it (per corner)."""

    rate_npm: float | None = None  # the rate at ``rated_load_n`` (or at any load when that is None)
    rated_load_n: float | None = None
    load_exponent: float = 0.0
    curve: tuple[tuple[float, float], ...] | None = None  # (deflection m, force N), increasing
    motion_ratio: float = 1.0

    @property
    def load_dependent(self) -> bool:
        return self.curve is not None or (self.rated_load_n is not None and self.load_exponent > 0)

    def spring_rate(self, spring_load_n: float) -> float:
        """N/m of the spring itself at a spring load [N]."""
        if self.curve is not None:
            return curve_rate(self.curve, spring_load_n)
        if self.rated_load_n is None or self.load_exponent == 0:
            return float(self.rate_npm)
        return float(self.rate_npm * (max(spring_load_n, 1e-9) / self.rated_load_n) ** self.load_exponent)

    def wheel_rate(self, wheel_load_n: float) -> float:
        """N/m at the wheel under a corner load [N] (the motion ratio squared times the spring's)."""
        r = self.motion_ratio
        return r * r * self.spring_rate(wheel_load_n / r)


def curve_rate(curve, load_n: float) -> float:
    """Slope of the monotone interpolant of a force-deflection table where the force is
    ``load_n`` (beyond the table: its end slope)."""
    c = np.array([p[0] for p in curve], float)
    f = np.array([p[1] for p in curve], float)
    from scipy.interpolate import PchipInterpolator  # 0.6 s of import that vehest info never needs

    spline = PchipInterpolator(c, f)
    if load_n <= f[0]:
        return float(spline.derivative()(c[0]))
    if load_n >= f[-1]:
        return float(spline.derivative()(c[-1]))
    # invert F(c) = load by bisection on the monotone interpolant
    lo, hi = float(c[0]), float(c[-1])
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if spline(mid) < load_n:
            lo = mid
        else:
            hi = mid
    return float(spline.derivative()(0.5 * (lo + hi)))


def corner_loads(sprung_kg: float, cg_to_front_m: float, wheelbase_m: float) -> tuple[float, float]:
    """Static sprung load on one front and one rear corner [N]."""
    b = wheelbase_m - cg_to_front_m
    return sprung_kg * G0 * b / wheelbase_m / 2, sprung_kg * G0 * cg_to_front_m / wheelbase_m / 2


def wheel_rates(front: SpringLaw, rear: SpringLaw, sprung_kg: float, cg_to_front_m: float,
                wheelbase_m: float) -> tuple[float, float]:
    wf, wr = corner_loads(sprung_kg, cg_to_front_m, wheelbase_m)
    return front.wheel_rate(wf), rear.wheel_rate(wr)


def load_elasticity(front: SpringLaw, rear: SpringLaw, sprung_kg: float, cg_to_front_m: float,
                    wheelbase_m: float, h: float = 0.01) -> float:
    """``e = d ln(k_f + k_r) / d ln m`` at ``sprung_kg``: how fast the heave rate grows with the load."""
    up = sum(wheel_rates(front, rear, sprung_kg * (1 + h), cg_to_front_m, wheelbase_m))
    dn = sum(wheel_rates(front, rear, sprung_kg * (1 - h), cg_to_front_m, wheelbase_m))
    return float(np.log(up / dn) / np.log((1 + h) / (1 - h)))


def amplification(elasticity: float) -> float:
    """``1 / (1 - e)``: a relative error of the rate or of the identified ``k/m`` becomes this many
    times as large in the mass once the rate follows the load (infinite at ``e >= 1``)."""
    return float("inf") if elasticity >= 1 else 1.0 / (1.0 - elasticity)
