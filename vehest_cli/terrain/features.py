"""Segment features, speed-invariant by construction (Ward and Iagnemma, section 4; issue 6).

The profile is cut into segments of ``segment_m`` (default 4 m, optional ``overlap``).  Per
segment: the periodogram (Hann window) of the profile, averaged into ``n_bins`` log-spaced
bins of the spatial band ``[band_lo, band_hi]`` cycles/m and log-scaled, plus band-limited
profile statistics (log rms, log slope rms, kurtosis, crest factor).

Why a fixed band: a wheel accelerometer sampled at ``rate`` resolves temporal frequencies up
to about ``usable_fraction x rate`` (the trip table's anti-alias filter), i.e. spatial
frequencies up to ``usable_hz / v`` at speed ``v``.  Above that the spectrum falls by decades
with speed, and those bins dominated a whitened PCA trained across speeds (22 % correct at
held-out speeds in a previous measurement).  So every feature comes from the band every
supported speed resolves: ``band_hi = usable_hz / max_speed_mps``, and a segment driven
faster than ``max_speed_mps`` (or slower than ``min_speed_mps``) is not classified
(``unknown``, reason ``speed``).  The profile's high-pass (a temporal 0.5 Hz) attenuates the
band's low end at low speed by a known amount, which is divided out per segment.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..errors import ConfigError

STAT_NAMES = ("log_rms", "log_slope_rms", "kurtosis", "crest")


@dataclass(frozen=True)
class FeatureSettings:
    segment_m: float = 8.0
    overlap: float = 0.0  # fraction of a segment
    dx: float = 0.02
    n_bins: int = 8
    band_lo: float = 0.5  # cycles/m
    band_hi: float = 1.17  # cycles/m; set from the table rate and max_speed_mps (band_for)
    min_speed_mps: float = 2.0
    max_speed_mps: float = 33.0
    highpass_hz: float = 0.5
    usable_fraction: float = 0.35

    def as_dict(self) -> dict:
        return asdict(self)

    @property
    def n_features(self) -> int:
        return bins_for(self) + len(STAT_NAMES)


def bins_for(s: FeatureSettings) -> int:
    """``n_bins``, or fewer when the segment's frequency resolution (1/segment_m) cannot fill
    them: a bin never averages less than one periodogram line."""
    lines = int(np.floor((s.band_hi - s.band_lo) * s.segment_m)) + 1
    return max(2, min(s.n_bins, lines))


def band_for(usable_hz: float, max_speed_mps: float, segment_m: float, lo: float | None = None) -> tuple[float, float]:
    """The spatial band every speed up to ``max_speed_mps`` resolves with an accelerometer
    resolving ``usable_hz``."""
    hi = min(usable_hz / max_speed_mps, 25.0)
    lo = max(2.0 / segment_m, 0.25) if lo is None else lo
    if hi <= lo * 1.5:
        raise ConfigError(f"terrain: resolving {usable_hz:g} Hz and up to {max_speed_mps:g} m/s the band "
                          f"[{lo:.2f}, {hi:.2f}] cycles/m is too narrow; raise resample.rate_hz, lower "
                          "max_speed_mps or use longer segments")
    return lo, hi


def segment_bounds(n: int, settings: FeatureSettings) -> list[tuple[int, int]]:
    length = int(round(settings.segment_m / settings.dx))
    stepn = max(1, int(round(length * (1 - settings.overlap))))
    return [(a, a + length) for a in range(0, n - length + 1, stepn)]


def _bin_matrices(n: int, s: FeatureSettings) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(line frequencies, averaging matrix lines -> bins, log-interpolation matrix over the
    bins that hold no periodogram line)."""
    nu = np.fft.rfftfreq(n, s.dx)
    edges = np.geomspace(s.band_lo, s.band_hi, bins_for(s) + 1)
    nb = edges.size - 1
    inside = (nu >= s.band_lo) & (nu <= s.band_hi)
    idx = np.clip(np.searchsorted(edges, nu, side="right") - 1, 0, nb - 1)
    A = np.zeros((nu.size, nb))
    A[np.flatnonzero(inside), idx[inside]] = 1.0
    counts = A.sum(axis=0)
    full = counts > 0
    A[:, full] /= counts[full]
    A = A[:, full]
    centres = np.log(np.sqrt(edges[:-1] * edges[1:]))
    eye = np.eye(int(full.sum()))
    # row k: weights on the filled bins; log-log interpolation for an empty bin
    W = np.array([[np.interp(centres[k], centres[full], eye[j]) for j in range(eye.shape[0])] for k in range(nb)])
    return nu, A, W


def features_batch(Z: np.ndarray, speeds: np.ndarray, s: FeatureSettings) -> np.ndarray:
    """Feature vectors of gap-free segments ``Z`` (n_segments, samples) driven at ``speeds``."""
    Z = np.atleast_2d(np.asarray(Z, float))
    n = Z.shape[1]
    nu, A, W = _bin_matrices(n, s)
    w = np.hanning(n)
    zc = Z - Z.mean(axis=1, keepdims=True)
    f = np.maximum(nu[None, :] * np.asarray(speeds, float)[:, None], 1e-9)
    gain = f ** 4 / (f ** 4 + s.highpass_hz ** 4)  # the profile's high-pass, undone
    from scipy import fft as sfft

    psd = np.abs(sfft.rfft(zc * w, axis=1)) ** 2 * 2 * s.dx / np.sum(w ** 2) / np.maximum(gain ** 2, 1e-6)
    bins = np.log10(psd @ A + 1e-18) @ W.T
    inside = (nu >= s.band_lo) & (nu <= s.band_hi)
    zb = sfft.irfft(sfft.rfft(zc, axis=1) * inside / np.maximum(gain, 1e-3), n, axis=1)
    rms = np.sqrt(np.mean(zb ** 2, axis=1)) + 1e-12
    slope = np.sqrt(np.mean(np.diff(zb, axis=1) ** 2, axis=1)) / s.dx + 1e-12
    kurt = np.mean(zb ** 4, axis=1) / rms ** 4
    crest = np.max(np.abs(zb), axis=1) / rms
    return np.column_stack([bins, np.log10(rms), np.log10(slope), kurt, crest])


def features(z: np.ndarray, speed: float, s: FeatureSettings) -> np.ndarray:
    """Feature vector of one gap-free segment driven at ``speed`` (m/s)."""
    return features_batch(z[None, :], np.array([speed]), s)[0]


def trip_segments(profile, s: FeatureSettings, z: np.ndarray | None = None, index: np.ndarray | None = None):
    """``(X, info)`` for every classifiable segment of a spatial profile; ``z``/``index``: the
    impulse-free profile and where its samples were in ``profile`` (default: as is).
    ``info`` rows: ``(t_start, t_end, x_start_m, x_end_m, speed, reason)`` with reason ``""``
    for a classified segment, or why not (``gap``, ``speed``)."""
    z = profile.z if z is None else z
    index = np.arange(z.size) if index is None else index
    bounds = segment_bounds(z.size, s)
    info, rows, speeds = [], [], []
    for a, b in bounds:
        ia, ib = index[a], index[b - 1]
        row = (float(profile.t[ia]), float(profile.t[ib]), float(profile.x[ia]), float(profile.x[ib]))
        v = float(np.mean(profile.v[index[a:b]]))
        if not np.isfinite(z[a:b]).all():
            info.append((*row, v, "gap"))
        elif not s.min_speed_mps <= v <= s.max_speed_mps:
            info.append((*row, v, "speed"))
        else:
            info.append((*row, v, ""))
            rows.append(a)
            speeds.append(v)
    if not rows:
        return np.zeros((0, s.n_features)), info
    length = bounds[0][1] - bounds[0][0]
    Z = z[np.asarray(rows)[:, None] + np.arange(length)[None, :]]
    return features_batch(Z, np.array(speeds), s), info
