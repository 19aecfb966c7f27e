"""The data-quality panel's saturation check: a clipped sensor against a trip's single peak."""

from __future__ import annotations

import numpy as np

from vehest_cli.report.quality import saturated_fraction


def _signal(rng, n=20_000):
    return np.round(np.cumsum(rng.normal(0, 0.02, n)) * 10) / 10  # a quantised, wandering rate


def test_a_sensor_clipped_again_and_again_is_full_scale():
    t = np.arange(20_000) / 100.0
    x = 3.0 * np.sin(2 * np.pi * 0.2 * t) + np.random.default_rng(0).normal(0, 0.05, t.size)
    clipped = np.clip(x, -2.0, 2.0)  # a sensor with a +-2 range meeting it twice a cycle
    beyond = np.mean(np.abs(x) >= 2.0)  # analytic: 1 - (2/pi) asin(2/3) = 0.535
    sat = saturated_fraction(np.repeat(clipped, 5), grid_per_source=5)  # each source sample held 5 grid samples
    assert abs(beyond - (1 - 2 / np.pi * np.arcsin(2 / 3))) < 0.01
    assert abs(sat - beyond) < 0.01


def test_a_trips_single_peak_held_by_quantisation_or_resampling_is_not_full_scale():
    rng = np.random.default_rng(1)
    x = _signal(rng)
    k = int(np.argmax(x))
    x[k:k + 6] = x[k]  # the top value held six samples, once
    assert saturated_fraction(x) == 0.0
    # a 10 Hz signal on a 100 Hz grid: each value repeats ten times, the peak too
    slow = np.repeat(_signal(rng, 2_000), 10)
    assert saturated_fraction(slow, grid_per_source=10) == 0.0
    assert saturated_fraction(slow, grid_per_source=1, min_runs=1) > 0.0  # the old rule flagged it

