"""Signal conditioning for the estimators (Pence et al., section 7; ALGORITHMS.md section 1).

* gravity and bias removal: subtract a slow mean, the output of a first-order low-pass with
  time constant ``tau`` (causal, started at the first sample) - or the whole-record mean
  when zero-phase is asked for;
* second-order low-pass ``H(s) = w^2 / (s^2 + 2 zeta w s + w^2)`` (default 5 Hz, zeta 0.7),
  discretised by the bilinear transform with pre-warping; causal by default (the estimators
  are recursive), or forward-backward (zero phase);
* decimation to the estimation rate after that low-pass (which is the anti-alias filter).

NaN gaps: each contiguous run is filtered on its own, so a gap never spreads.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from .runs import true_runs


def _runs(x: np.ndarray):
    ok = ~np.isnan(x)
    if not ok.any():
        return
    for a, b in true_runs(ok):
        yield a, b


def biquad_lowpass(fs_hz: float, cutoff_hz: float, zeta: float) -> tuple[np.ndarray, np.ndarray]:
    """(b, a) of the bilinear-transformed 2nd-order low-pass, pre-warped at the cut-off, which
    must lie below the Nyquist frequency ``fs_hz / 2``."""
    if not 0 < cutoff_hz < fs_hz / 2:
        raise ConfigError(f"a low-pass at {cutoff_hz:g} Hz needs a signal sampled above {2 * cutoff_hz:g} Hz; this "
                          f"one is at {fs_hz:g} Hz (Nyquist {fs_hz / 2:g} Hz): lower the cut-off or raise the rate")
    w = 2 * fs_hz * np.tan(np.pi * cutoff_hz / fs_hz)  # pre-warped rad/s
    k = 2 * fs_hz
    a0 = k * k + 2 * zeta * w * k + w * w
    b = np.array([w * w, 2 * w * w, w * w]) / a0
    a = np.array([1.0, (2 * w * w - 2 * k * k) / a0, (k * k - 2 * zeta * w * k + w * w) / a0])
    return b, a


def lowpass(x: np.ndarray, fs_hz: float, cutoff_hz: float = 5.0, zeta: float = 0.7,
            zero_phase: bool = False) -> np.ndarray:
    from scipy.signal import filtfilt, lfilter, lfilter_zi

    b, a = biquad_lowpass(fs_hz, cutoff_hz, zeta)
    out = np.full(x.shape, np.nan)
    for s, e in _runs(x):
        seg = x[s:e]
        if zero_phase and seg.size > 12:
            out[s:e] = filtfilt(b, a, seg)
        else:
            out[s:e], _ = lfilter(b, a, seg, zi=lfilter_zi(b, a) * seg[0])
    return out


def remove_bias(x: np.ndarray, fs_hz: float, tau_s: float = 20.0, zero_phase: bool = False) -> np.ndarray:
    """Subtract gravity and bias: a slow running mean (causal), or the record mean."""
    from scipy.signal import lfilter

    out = np.full(x.shape, np.nan)
    alpha = 1.0 - np.exp(-1.0 / (tau_s * fs_hz))
    for s, e in _runs(x):
        seg = x[s:e]
        if zero_phase:
            out[s:e] = seg - seg.mean()
        else:
            # running mean started at the mean of the first second, not at zero
            start = seg[: int(fs_hz)].mean()
            mean, _ = lfilter([alpha], [1, alpha - 1], seg, zi=[start * (1 - alpha)])
            out[s:e] = seg - mean
    return out


def decimate(x: np.ndarray, factor: int) -> np.ndarray:
    """Every ``factor``-th sample (call after :func:`lowpass`, the anti-alias filter)."""
    return x[::factor] if factor > 1 else x
