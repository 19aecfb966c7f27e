"""The terrain chain's vectorised parts against plain references written here: the segment
bookkeeping (gap / speed / classified) against a loop over segments, the spectral bins
against scipy's periodogram, the impulse mask's growth against a convolution, the
multi-wheel resampling against one wheel at a time, and the shared-spectra path of the
features and coherence against each wheel computed alone."""

from __future__ import annotations

import numpy as np
from scipy import signal

from vehest_cli.terrain.features import (FeatureSettings, _bin_matrices, coherence_batch, features_batch,
                                         segment_bounds, trip_segments)
from vehest_cli.terrain.impulses import detect
from vehest_cli.terrain.spatial import SpatialProfile, spatial_profile, spatial_profiles

S = FeatureSettings(segment_m=4.0, band_lo=0.5, band_hi=5.0, n_bins=8, coherence=True, max_speed_mps=30.0)


def _profile(rng, n: int = 20_000, dx: float = 0.02) -> SpatialProfile:
    x = np.arange(n) * dx
    z = np.cumsum(rng.standard_normal(n)) * 1e-4
    v = np.interp(x, [0, x[-1] / 3, 2 * x[-1] / 3, x[-1]], [1.0, 12.0, 35.0, 10.0])  # slow, fine, fast
    return SpatialProfile(x, z, x / 10.0, v, dx)


def test_segment_reasons_and_rows_match_a_loop_over_segments():
    rng = np.random.default_rng(3)
    prof = _profile(rng)
    zs = [prof.z.copy(), prof.z.copy() + 1e-4 * rng.standard_normal(prof.z.size)]
    zs[0][3_000:3_050] = np.nan  # a gap in one wheel only
    zs[1][9_199] = np.inf  # the last sample of a segment (9000-9199)
    index = np.arange(prof.z.size)
    X, info = trip_segments(prof, S, index=index, zs=zs, pairs=[(0, 1)])
    ref = []
    for a, b in segment_bounds(prof.z.size, S):
        v = float(np.mean(prof.v[a:b]))
        reason = ("gap" if not all(np.isfinite(z[a:b]).all() for z in zs)
                  else "speed" if not S.min_speed_mps <= v <= S.max_speed_mps else "")
        ref.append((prof.t[a], prof.t[b - 1], prof.x[a], prof.x[b - 1], v, reason))
    assert [r[5] for r in info] == [r[5] for r in ref]
    np.testing.assert_allclose(np.array([r[:5] for r in info]), np.array([r[:5] for r in ref]), rtol=0, atol=1e-12)
    assert {"gap", "speed", ""} <= {r[5] for r in info}
    keep = [i for i, r in enumerate(ref) if r[5] == ""]
    assert X.shape[0] == len(keep)
    # the first classified segment's features, each wheel alone, then averaged
    a, b = segment_bounds(prof.z.size, S)[keep[0]]
    v = np.array([ref[keep[0]][4]])
    alone = np.mean([features_batch(z[a:b][None, :], v, S)[0] for z in zs], axis=0)
    np.testing.assert_allclose(X[0, :alone.size], alone, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(X[0, alone.size:], coherence_batch(zs[0][a:b][None, :], zs[1][a:b][None, :], v, S)[0],
                               rtol=1e-10, atol=1e-12)


def test_spectral_bins_are_the_hann_periodogram_averaged_over_each_bin():
    rng = np.random.default_rng(4)
    n = int(S.segment_m / S.dx)
    Z = rng.standard_normal((5, n)) * 1e-3
    speeds = np.full(5, 25.0)
    got = features_batch(Z, speeds, S)
    nu, psd = signal.periodogram(Z, fs=1 / S.dx, window=np.hanning(n), detrend="constant", scaling="density", axis=1)
    f = nu * 25.0
    gain = f ** 4 / (f ** 4 + S.highpass_hz ** 4)
    psd[:, 1:] /= np.maximum(gain[1:] ** 2, 1e-6)
    _nu, A, W = _bin_matrices(n, S)
    np.testing.assert_allclose(got[:, :W.shape[0]], np.log10(psd @ A + 1e-18) @ W.T, rtol=1e-9)


def test_an_impulse_is_grown_by_its_margin_on_each_side():
    rng = np.random.default_rng(5)
    dx = 0.02
    z = rng.standard_normal(20_000) * 1e-3
    z[7_000:7_005] += 0.05
    z[12_000] += 0.08
    z[4_000:4_100] = np.nan
    hit, ratio = detect(z, dx, grow_m=0.2)
    raw = np.nan_to_num(ratio) > 3.0
    g = int(round(0.2 / dx))
    ref = np.convolve(raw.astype(float), np.ones(2 * g + 1), mode="same") > 0.5
    assert hit.any() and np.array_equal(hit, ref)


def test_the_impulse_detector_in_blocks_is_the_detector_over_the_whole_profile():
    """Blocks with their halo give the one-pass result: the same mask, the same NaN, the
    ratio to rounding, with impulses and gaps on and next to the block edges."""
    rng = np.random.default_rng(8)
    dx, block = 0.02, 5_000
    z = np.cumsum(rng.standard_normal(43_210)) * 1e-5 + rng.standard_normal(43_210) * 1e-3
    for at in (4_990, 5_000, 10_003, 19_999, 30_000, 43_100):  # impulses at and beside the edges
        z[at:at + 4] += 0.05 * rng.choice([-1, 1])
    z[14_990:15_020] = np.nan  # a gap across an edge
    z[:40] = np.nan
    whole = detect(z, dx, block=10 ** 9)
    blocked = detect(z, dx, block=block)
    assert whole[0].sum() > 100
    np.testing.assert_array_equal(blocked[0], whole[0])
    np.testing.assert_array_equal(np.isnan(blocked[1]), np.isnan(whole[1]))
    np.testing.assert_allclose(blocked[1], whole[1], rtol=1e-7, atol=1e-9)


def test_the_resampling_in_blocks_is_the_resampling_at_once(monkeypatch):
    """Blocks of grid points (threads take them in any order) give exactly the whole-array
    result, across stops and gaps."""
    from vehest_cli.terrain import spatial

    t, speed, heights = _wheels_driving(40, 2, seed=9, v0=6, stop=(6000, 6600), gap=(9000, 9100, 0))
    monkeypatch.setattr(spatial, "BLOCK", 10 ** 9)
    whole = spatial_profiles(t, heights, speed, 0.02, 0.5)
    monkeypatch.setattr(spatial, "BLOCK", 777)
    backwards = lambda fn, items: [fn(i) for i in reversed(list(items))]  # noqa: E731
    blocked = spatial_profiles(t, heights, speed, 0.02, 0.5, mapper=backwards)
    assert whole[0].z.size > 10 * 777
    for a, b in zip(whole, blocked):
        np.testing.assert_array_equal(a.z, b.z)


def test_segment_features_in_blocks_are_the_features_of_the_whole_set(monkeypatch):
    """Blocks of segments (threads take them in any order) give the whole set's features and
    coherence, row for row."""
    from vehest_cli.terrain import features

    rng = np.random.default_rng(10)
    n = 60_000
    x = np.arange(n) * 0.02
    zl, zr = (np.cumsum(rng.standard_normal(n)) * 1e-4 for _ in range(2))
    zl[20_000:20_300] = np.nan
    prof = SpatialProfile(x, zl, x / 10.0, 8 + 4 * np.sin(x / 50.0), 0.02)
    s = FeatureSettings(coherence=True)
    monkeypatch.setattr(features, "SEGMENT_BLOCK", 10 ** 9)
    whole, info = trip_segments(prof, s, zs=[zl, zr], pairs=[(0, 1)])
    monkeypatch.setattr(features, "SEGMENT_BLOCK", 7)
    backwards = lambda fn, items: [fn(i) for i in reversed(list(items))][::-1]  # noqa: E731
    blocked, info_b = trip_segments(prof, s, zs=[zl, zr], pairs=[(0, 1)], mapper=backwards)
    assert whole.shape[0] > 3 * 7 and info == info_b
    np.testing.assert_allclose(blocked, whole, rtol=1e-12, atol=1e-14)


def _wheels_driving(seconds: float, wheels: int, seed: int, v0: float, stop: tuple, gap: tuple, fs: float = 500.0):
    """(t, speed, heights): random-walk road heights under ``wheels`` wheels at a varying
    speed from ``v0`` m/s, with a stop (sample range) and one wheel's gap (start, end, wheel)."""
    t = np.arange(int(seconds * fs)) / fs
    speed = v0 + 4 * np.sin(t / (v0 - 1)) ** 2
    speed[stop[0]:stop[1]] = 0.0
    rng = np.random.default_rng(seed)
    heights = np.cumsum(rng.standard_normal((t.size, wheels)), axis=0) * 1e-4
    heights[gap[0]:gap[1], gap[2]] = np.nan
    return t, speed, heights


def test_several_wheels_resample_as_each_wheel_alone():
    t, speed, heights = _wheels_driving(30, 3, seed=6, v0=5, stop=(4000, 4500), gap=(100, 140, 1))
    both = spatial_profiles(t, heights, speed, 0.02, 0.5, mapper=lambda fn, items: list(map(fn, items)))
    for j in range(3):
        alone = spatial_profile(t, heights[:, j], speed, 0.02, 0.5)
        np.testing.assert_array_equal(both[j].z, alone.z)
        np.testing.assert_array_equal(both[j].t, alone.t)
