"""The interactive report's data: channel envelopes against a per-bin loop, the spectra against
Parseval and a known tone, and the bounds on what a page carries (a foreign signals.csv refused:
tests/test_report.py)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import welch

from vehest_cli.report.timeline import MAX_BINS, bin_edges, envelope, spectra, timeline


def _reference(t, x, edges):
    """The envelope by a plain loop over bins."""
    out = {"mean": [], "min": [], "max": []}
    for a, b in zip(edges[:-1], edges[1:]):
        m = (t >= a) & (t < b) & np.isfinite(x)
        v = x[m]
        out["mean"].append(v.mean() if v.size else np.nan)
        out["min"].append(v.min() if v.size else np.nan)
        out["max"].append(v.max() if v.size else np.nan)
    return {k: np.array(v) for k, v in out.items()}


def test_the_envelope_equals_a_per_bin_loop_and_keeps_every_peak():
    rng = np.random.default_rng(1)
    t = np.arange(20_000) / 500.0
    x = rng.normal(size=t.size)
    x[rng.integers(0, t.size, 300)] = np.nan  # dropouts
    x[12_345] = 40.0  # one spike, between any two plotted points
    edges, width = bin_edges(t[0], t[-1], 1 / 500.0, max_bins=700)
    assert edges.size - 1 <= 700 and edges[0] < t[0] and t[-1] < edges[-1]
    got, ref = envelope(t, x, edges), _reference(t, x, edges)
    for k in ("mean", "min", "max"):
        np.testing.assert_allclose(got[k], ref[k], rtol=1e-12, atol=1e-12, equal_nan=True)
    assert np.nanmax(got["max"]) == 40.0


def test_an_hour_at_500_hz_is_at_most_max_bins_and_a_short_trip_keeps_every_sample():
    t = np.arange(0, 3600, 1 / 500.0)
    cols = {"t": t, "accel_z_fl": np.sin(t), "speed": np.full(t.size, 20.0)}
    tl = timeline(cols)
    assert len(tl["t_s"]) <= MAX_BINS and set(tl) == {"t_s", *(f"{c}_{s}" for c in ("speed", "accel_z_fl")
                                                           for s in ("mean", "min", "max"))}
    short = {"t": np.arange(1000) / 100.0, "speed": np.arange(1000.0)}
    tl = timeline(short)
    np.testing.assert_array_equal(tl["speed_mean"], short["speed"])  # one sample a bin


def test_a_slower_series_is_sampled_at_the_bins_not_broken_into_dots():
    t = np.arange(0, 60, 0.002)
    ts = np.arange(0, 60, 0.1)  # the longitudinal step's 10 Hz grade on a 500 Hz trip
    tl = timeline({"t": t, "speed": np.ones(t.size)}, {"grade_rad": (ts, 0.01 * ts)})
    g = tl["grade_rad_mean"]
    inside = tl["t_s"] <= ts[-1]
    assert np.isfinite(g[inside]).all()
    np.testing.assert_allclose(g[inside], 0.01 * tl["t_s"][inside], atol=1e-12)


def test_the_spectrum_of_a_tone_peaks_at_its_frequency_and_integrates_to_its_variance():
    fs, f0, amp = 500.0, 12.5, 3.0
    t = np.arange(60_000) / fs
    rng = np.random.default_rng(2)
    x = amp * np.sin(2 * np.pi * f0 * t) + 0.1 * rng.normal(size=t.size)
    sp = spectra({"accel_z_fl": x}, fs)
    f, p = sp["f_hz"], sp["accel_z_fl_psd"]
    assert abs(f[np.argmax(p)] - f0) <= fs / 2048
    var = np.sum(p) * (f[1] - f[0])  # Parseval: the PSD's integral is the signal's variance
    assert var == pytest.approx(amp ** 2 / 2 + 0.01, rel=0.02)


def test_a_gap_is_never_bridged():
    fs = 500.0
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=10_000), 5 * rng.normal(size=6_000)
    x = np.r_[a, np.full(100, np.nan), b]
    sp = spectra({"accel_z_body": x}, fs)
    fa, pa = welch(a, fs=fs, nperseg=2048)
    _, pb = welch(b, fs=fs, nperseg=2048)
    na, nb = 1 + (a.size - 2048) // 1024, 1 + (b.size - 2048) // 1024
    np.testing.assert_allclose(sp["accel_z_body_psd"], (na * pa + nb * pb) / (na + nb), rtol=1e-12)
    assert spectra({"accel_z_body": np.full(5000, np.nan)}, fs) == {}
