"""The aligner against analytic signals and plain numpy interpolation."""

from __future__ import annotations

import numpy as np
import pytest

from vehest_cli.errors import TimestampError
from vehest_cli.io.align import ChannelSpec, Grid, GroupAligner, Stream, align, assemble, lowpass_fir

NS = 1_000_000_000


def _times(fs, seconds, offset_ns=0, jitter=0.0, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(int(fs * seconds)) / fs
    t = t + rng.uniform(0, jitter / fs, t.size)
    return np.round(t * NS).astype(np.int64) + offset_ns


def test_slow_continuous_channel_is_plain_linear_interpolation():
    t = _times(20, 30, offset_ns=1_234_567, jitter=0.3)
    v = np.random.default_rng(1).normal(size=t.size).cumsum()
    t0, grid, cols, _ = align([Stream("x", t, v)], rate_hz=100, max_gap_s=0.5, t0_ns=0)
    inside = (grid >= t[0]) & (grid <= t[-1])
    ref = np.interp(grid[inside].astype(float), t.astype(float), v)
    np.testing.assert_allclose(cols["x"][inside], ref, rtol=0, atol=1e-12)
    assert np.isnan(cols["x"][~inside]).all()


def test_discrete_channel_holds_the_last_value():
    t = np.array([0, 250, 600, 1000], np.int64) * 1_000_000  # ms
    v = np.array([1.0, 2.0, 3.0, 4.0])
    _, grid, cols, _ = align([Stream("gear", t, v, kind="discrete")], rate_hz=10, max_gap_s=1.0)
    expect = np.array([1, 1, 1, 2, 2, 2, 3, 3, 3, 3, 4], float)
    np.testing.assert_array_equal(cols["gear"], expect)


def test_antialiasing_keeps_the_passband_and_removes_what_would_alias():
    """500 Hz source onto 100 Hz: a 5 Hz tone passes; a 120 Hz tone (would alias to 20 Hz) is gone."""
    t = _times(500, 20)
    ts = t / NS
    v = np.sin(2 * np.pi * 5 * ts) + np.sin(2 * np.pi * 120 * ts)
    _, grid, cols, stats = align([Stream("a", t, v)], rate_hz=100, max_gap_s=0.5)
    g = grid / NS
    out = cols["a"][100:-100]
    err = out - np.sin(2 * np.pi * 5 * g[100:-100])
    assert np.abs(err).max() < 2e-3  # linear interpolation between filtered samples
    # what remains at 20 Hz (the alias) is below -60 dB
    spectrum = np.abs(np.fft.rfft(err * np.hanning(err.size))) / (err.size / 4)
    freqs = np.fft.rfftfreq(err.size, 0.01)
    assert spectrum[np.argmin(np.abs(freqs - 20))] < 1e-3
    assert stats["a"]["rate_hz"] == pytest.approx(500, rel=1e-6)


def test_fir_has_unit_gain_and_the_stopband():
    h = lowpass_fir(500, 40, 5)
    assert h.sum() == pytest.approx(1.0)
    assert h.size % 2 == 1 and np.allclose(h, h[::-1])
    w = np.fft.rfftfreq(8192, 1 / 500)
    H = np.abs(np.fft.rfft(h, 8192))
    assert H[w < 25].min() > 0.999
    assert H[w > 60].max() < 1e-3


def test_gaps_are_nan_never_bridged():
    t1 = _times(50, 5)
    t2 = _times(50, 5, offset_ns=8 * NS)  # a 3 s hole
    t = np.r_[t1, t2]
    v = np.ones(t.size)
    _, grid, cols, stats = align([Stream("x", t, v)], rate_hz=100, max_gap_s=0.5)
    in_gap = (grid > t1[-1]) & (grid < t2[0])
    assert np.isnan(cols["x"][in_gap]).all()
    assert np.allclose(cols["x"][(grid <= t1[-1]) | (grid >= t2[0])], 1.0)
    assert stats["x"]["gaps"] == 1
    assert stats["x"]["longest_gap_s"] == pytest.approx(3.02, abs=0.01)


def test_out_of_order_samples_are_sorted_and_counted():
    t = _times(50, 4)
    v = t / NS
    perm = np.arange(t.size)
    perm[10], perm[11] = perm[11], perm[10]
    _, grid, cols, stats = align([Stream("x", t[perm], v[perm])], rate_hz=100, max_gap_s=0.5, t0_ns=0)
    ok = ~np.isnan(cols["x"])
    np.testing.assert_allclose(cols["x"][ok], grid[ok] / NS, atol=1e-12)
    assert stats["x"]["sorted"] == 1


@pytest.mark.parametrize("policy,expect", [("keep_last", 3.0), ("mean", 2.0)])
def test_duplicate_timestamps(policy, expect):
    t = np.array([0, 10, 10, 20], np.int64) * 1_000_000
    v = np.array([0.0, 1.0, 3.0, 0.0])
    _, grid, cols, stats = align([Stream("x", t, v)], rate_hz=100, max_gap_s=0.5, duplicates=policy)
    assert cols["x"][1] == pytest.approx(expect)
    assert stats["x"]["duplicates"] == 1


def test_duplicate_timestamps_error_policy():
    t = np.array([0, 10, 10, 20], np.int64) * 1_000_000
    with pytest.raises(TimestampError, match="duplicated timestamps"):
        align([Stream("x", t, np.zeros(4))], rate_hz=100, max_gap_s=0.5, duplicates="error")


def test_streaming_in_small_chunks_equals_one_pass():
    """Output must not depend on how the reader happened to batch the rows."""
    rng = np.random.default_rng(3)
    t = _times(500, 30, jitter=0.05, seed=4)
    t = np.r_[t[:5000], t[5600:]]  # with a gap
    a = rng.normal(size=t.size)
    b = np.where(np.arange(t.size) % 3 == 0, rng.normal(size=t.size), np.nan)  # a sparse (muxed) channel
    specs = [ChannelSpec("a"), ChannelSpec("b"), ChannelSpec("c", kind="discrete")]

    def run(process_rows, pieces):
        grid = Grid(int(t[0]), 100.0)
        g = GroupAligner(grid, specs, lambda r: {"a": r["a"], "b": r["b"], "c": np.floor(r["a"])}, 0.05,
                         process_rows=process_rows)
        for idx in np.array_split(np.arange(t.size), pieces):
            g.push(t[idx], {"a": a[idx], "b": b[idx]})
        return assemble([g])

    n1, c1, _ = run(10**9, 1)
    n2, c2, _ = run(700, 37)
    assert n1 == n2
    for k in c1:
        np.testing.assert_allclose(c2[k], c1[k], rtol=0, atol=1e-12, equal_nan=True)


def test_column_chunks_match_a_plain_array_written_in_place():
    """_ChannelState keeps grid values as chunks: in order, after a skip (NaN between), over a
    rewrite of points already written, and finished longer than written, it equals a NaN array
    written slice by slice."""
    from vehest_cli.io.align import _ChannelState

    rng = np.random.default_rng(5)
    st = _ChannelState(ChannelSpec("x", "continuous"))
    ref = np.full(400, np.nan)
    for k0, n in ((0, 50), (50, 30), (120, 40), (100, 30), (160, 1), (150, 5), (200, 0)):
        v = rng.normal(size=n)
        st.put(k0, v)
        ref[k0:k0 + n] = v
    assert st.filled == 200  # an empty put at 200 fills the NaN up to it
    np.testing.assert_array_equal(st.finish(400), ref)
    assert st.filled == 0 and st.chunks == []
    assert st.finish(0).size == 0  # a channel that never got a value: an empty column, then all NaN
    np.testing.assert_array_equal(st.finish(3), np.full(3, np.nan))
