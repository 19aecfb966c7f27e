"""Signal conditioning and regressor filters against scipy's own designs."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal

from vehest_cli.dsp.filters import biquad_lowpass, lowpass, remove_bias
from vehest_cli.estimators.regressors import lambda_filters


@settings(max_examples=40, deadline=None)
@given(fs=st.sampled_from([50.0, 100.0, 200.0, 500.0]), fc_frac=st.floats(0.01, 0.4))
def test_biquad_is_scipys_butterworth_at_zeta_0707(fs, fc_frac):
    fc = fc_frac * fs
    b, a = biquad_lowpass(fs, fc, 1 / np.sqrt(2))
    bs, as_ = signal.butter(2, fc, fs=fs)  # bilinear with pre-warping, like ours
    np.testing.assert_allclose(b, bs, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(a, as_, rtol=1e-9, atol=1e-12)


@settings(max_examples=30, deadline=None)
@given(w=st.floats(2.0, 30.0), zeta=st.floats(0.3, 1.5))
def test_lambda_filters_are_the_bilinear_transforms(w, zeta):
    fs = 100.0
    den = [1.0, 2 * zeta * w, w * w]
    for (b, a), num in zip(lambda_filters(fs, w, zeta), ([1.0], [1.0, 0.0], [1.0, 0.0, 0.0])):
        bz, az = signal.bilinear(num, den, fs=fs)
        bz = np.r_[np.zeros(3 - bz.size), bz] if bz.size < 3 else bz
        np.testing.assert_allclose(b, bz / az[0], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(a, az / az[0], rtol=1e-9, atol=1e-12)


def test_lowpass_gain_and_nan_runs():
    fs = 100.0
    t = np.arange(6000) / fs
    x = np.sin(2 * np.pi * 1.0 * t) + np.sin(2 * np.pi * 30.0 * t)
    x[3000:3050] = np.nan
    y = lowpass(x, fs, 5.0, 0.7)
    assert np.isnan(y[3000:3050]).all() and np.isfinite(y[3050:]).all()
    tail = slice(4000, 6000)
    assert np.std(y[tail]) == pytest.approx(np.std(np.sin(2 * np.pi * t[tail])), rel=0.05)  # 1 Hz passes
    y0 = lowpass(x, fs, 5.0, 0.7, zero_phase=True)
    assert np.abs(y0[4000:5500] - np.sin(2 * np.pi * t[4000:5500])).max() < 0.05  # zero phase: no lag (away from the ends)


def test_remove_bias_takes_out_gravity_and_a_bias():
    fs = 100.0
    t = np.arange(20000) / fs
    x = 9.80665 + 0.13 + 0.5 * np.sin(2 * np.pi * 1.5 * t)
    y = remove_bias(x, fs, tau_s=20.0)
    assert abs(np.mean(y[10000:])) < 0.01
    assert np.std(y[10000:]) == pytest.approx(0.5 / np.sqrt(2), rel=0.02)
