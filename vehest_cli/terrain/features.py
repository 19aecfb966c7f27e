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

**Left-right coherence** (issue 17, ``coherence``; needs a left and a right wheel of one axle):
per band, the in-phase part of the two tracks' normalised cross-spectrum over the segment,

    rho_b = Re sum_{n in b} L(n) R*(n) / sqrt(sum |L(n)|^2 sum |R(n)|^2)

(Hann-windowed periodograms, averaged over the axles).  A random road's tracks decorrelate at
short wavelengths (ISO 8608 roads; Bogsjö, Vehicle System Dynamics 2008, coherence falling
with frequency), and cracks and potholes lie under one wheel, while a cobble or brick joint, a
sett row or an expansion joint runs across the lane and meets both wheels at once.  Three
bands split the fixed band; two more lie above it (``band_hi`` to ``2 band_hi`` to
``4 band_hi``, at most 25 cycles/m), where brick joints are, and are used only at speeds
that resolve them (``usable_hz / v``, with ``usable_hz = band_hi x max_speed_mps``); a band a
segment's speed does not resolve reads 0 (no coherence), and training shows the classifier
copies of its segments as if driven faster (layout 1: ``mask_unresolved``) so that it does not learn to
expect a band only slow driving resolves.  On the randomised benchmark
(``benchmarks/bench_terrain_random.py``) this raised held-out accuracy from 79 to about 87 %.

**Layout 2** (``coherence_layout``, train-terrain's default): above 16.5 m/s a 500 Hz
accelerometer does not resolve layout 1's band 5.3-10.6 cycles/m as a whole, so fast segments
lost the one feature that tells brick from rough asphalt: on the families' *true* profiles,
features and classifier trained and tested at 25 m/s, 75.6 % of segments were right and brick
43 % (87.6 % at 15 m/s; ``benchmarks/bench_terrain_ceiling.py --speed``).  Brick's joints
and asphalt's cracks differ in coherence from about 4 cycles/m up (a separation of 1.6 standard
deviations at 4.9 cycles/m, 3.7 at 7, 5.6 at 10 on the simulator's families), so layout 2
gives the fixed band's top half-octave a band of its own, splits the bands above it into
half-octaves, and uses each as far as the segment's speed resolves it (the lines up to
``usable_hz / v``, when that is at least ``PARTIAL`` times the band's lower edge).  A speed
copy is computed from the segment's own spectra at the faster speed (``trip_segments``
``coherence_at``: the lines that speed resolves); ``mask_unresolved``, which has only the
feature vector, zeroes the bands the faster speed leaves unused and keeps the others' values
(for a band that speed would use only in part, an approximation; the ceiling benchmark's
copies).  On the ceiling at 25 m/s layout 2 gives 83.7 % (92.8 % with the continuity prior)
where layout 1 gave 75.6 % (79.0 %); on the randomised benchmark
held-out accuracy rose from 90.5 to 93.5 % and at held-out speeds from 91.4 to 92.8 % (fresh
set: 88.6 to 93.3 % and 86.1 to 93.3 %; docs/benchmarks.md).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from functools import lru_cache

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
    coherence: bool = False  # left-right coherence features (module docstring); models before 0.3 lack it
    coherence_layout: int = 1  # 1: five bands, each used only where fully resolved; 2: half-octave bands at the
    # top, each used as far as the segment's speed resolves it (module docstring); a model.json without it: 1

    def as_dict(self) -> dict:
        return asdict(self)

    @property
    def n_features(self) -> int:
        return bins_for(self) + len(STAT_NAMES) + (len(coherence_bands(self)) if self.coherence else 0)

    @property
    def usable_hz(self) -> float:
        """The temporal bandwidth the band was set from (``band_for``; lowered with the top speed
        for a slower sensor by ``model.trip_settings``)."""
        return self.band_hi * self.max_speed_mps


NYQUIST_CPM = 25.0  # the 0.02 m grid's Nyquist spatial frequency
SEGMENT_BLOCK = 128  # segments whose features are computed together (their arrays fit in cache)


def coherence_bands(s: FeatureSettings) -> list[tuple[float, float]]:
    """The coherence bands [cycles/m].  Layout 1: the fixed band in three log-spaced parts, then
    up to two octaves above it.  Layout 2: the same three parts with the top half-octave of the
    fixed band on its own, then half-octave bands up to two octaves above it.  Both stop at the
    grid's Nyquist frequency."""
    edges = np.geomspace(s.band_lo, s.band_hi, 4)
    if s.coherence_layout == 2:
        edges = np.r_[edges[:-1], s.band_hi / np.sqrt(2), s.band_hi] if edges[2] < s.band_hi / np.sqrt(2) \
            else edges
    bands = [(float(a), float(b)) for a, b in zip(edges[:-1], edges[1:])]
    step, n_up, least = (np.sqrt(2), 4, 1.1) if s.coherence_layout == 2 else (2.0, 2, 1.2)
    lo = s.band_hi
    for _ in range(n_up):
        hi = min(step * lo, NYQUIST_CPM * 0.96)
        if hi < least * lo:
            break
        bands.append((lo, hi))
        lo = hi
    return bands


PARTIAL = 1.15  # layout 2: a band above the fixed one is used when the speed resolves this much of its lower edge


def resolved_limit(s: FeatureSettings, speeds: np.ndarray) -> np.ndarray:
    """The highest spatial frequency [cycles/m] each segment's speed resolves, ``usable_hz / v``."""
    return s.usable_hz / np.maximum(np.asarray(speeds, float), 1e-9)


def band_used(s: FeatureSettings, speeds: np.ndarray) -> np.ndarray:
    """(segments, bands): whether each coherence band is used at each segment's speed.  Layout 1:
    a band's upper edge resolved; layout 2: ``PARTIAL`` times its lower edge (the bands inside the
    fixed one always are)."""
    lim = resolved_limit(s, speeds)[:, None]
    bands = coherence_bands(s)
    lo = np.array([a for a, _b in bands])[None, :]
    hi = np.array([b for _a, b in bands])[None, :]
    if s.coherence_layout == 2:
        return (lim >= np.minimum(PARTIAL * lo, hi)) | (hi <= s.band_hi * (1 + 1e-9))
    return lim >= hi


def bins_for(s: FeatureSettings) -> int:
    """``n_bins``, or fewer when the segment's frequency resolution (1/segment_m) cannot fill
    them: a bin never averages less than one periodogram line."""
    lines = int(np.floor((s.band_hi - s.band_lo) * s.segment_m)) + 1
    return max(2, min(s.n_bins, lines))


LOWEST_CPM = 0.125  # the band's lowest edge [cycles/m]: 8 m waves, 0.5 Hz (the profile's high-pass) at 4 m/s


def band_for(usable_hz: float, max_speed_mps: float, segment_m: float, lo: float | None = None) -> tuple[float, float]:
    """The spatial band every speed up to ``max_speed_mps`` resolves with an accelerometer
    resolving ``usable_hz``.  Its lower edge is the segment's first periodogram line,
    ``1 / segment_m`` (Ward and Iagnemma's ``f_min = 1 / L``), but not below ``LOWEST_CPM``:
    longer waves are the paper's "small hills and slopes", and at walking pace they fall under the
    profile's high-pass.  The edge was the second line before (``2 / segment_m``, at least 0.25;
    a model keeps the band it was trained with): on the randomised benchmark the first line raised
    each segment's own accuracy by 1.3-2.4 points on both sets, and the held-out and held-out-speed
    scores by 0-1.3 (docs/benchmarks.md)."""
    hi = min(usable_hz / max_speed_mps, 25.0)
    lo = max(1.0 / segment_m, LOWEST_CPM) if lo is None else lo
    if hi < lo * 3:  # fewer than three lines of a 1/lo segment: the limit 1.5x the second line set before
        raise ConfigError(f"terrain: resolving {usable_hz:g} Hz and up to {max_speed_mps:g} m/s the band "
                          f"[{lo:.2f}, {hi:.2f}] cycles/m is too narrow; raise resample.rate_hz, lower "
                          "max_speed_mps or use longer segments")
    return lo, hi


def segment_bounds(n: int, settings: FeatureSettings) -> list[tuple[int, int]]:
    length = int(round(settings.segment_m / settings.dx))
    stepn = max(1, int(round(length * (1 - settings.overlap))))
    return [(a, a + length) for a in range(0, n - length + 1, stepn)]


@lru_cache(maxsize=16)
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
    for arr in (nu, A, W):  # cached: shared by every call
        arr.setflags(write=False)
    return nu, A, W


def _spectra(Z: np.ndarray, dx: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(line frequencies, mean-removed segments, their Hann-windowed rfft): what the features
    and the coherence of one wheel share (computed once per wheel)."""
    from scipy import fft as sfft

    Z = np.atleast_2d(np.asarray(Z, float))
    n = Z.shape[1]
    zc = Z - Z.mean(axis=1, keepdims=True)
    return np.fft.rfftfreq(n, dx), zc, sfft.rfft(zc * np.hanning(n), axis=1)


def _power(S: np.ndarray) -> np.ndarray:
    """``|S|^2`` without the square root ``np.abs`` takes."""
    return S.real * S.real + S.imag * S.imag


def _highpass_gain(nu: np.ndarray, speeds: np.ndarray, s: FeatureSettings) -> np.ndarray:
    """The profile's temporal high-pass ``f^4 / (f^4 + f_hp^4)`` at ``f = nu v`` per segment."""
    f = np.maximum(nu[None, :] * np.asarray(speeds, float)[:, None], 1e-9)
    f4 = f * f
    f4 *= f4
    return f4 / (f4 + s.highpass_hz ** 4)


def features_batch(Z: np.ndarray, speeds: np.ndarray, s: FeatureSettings, _pre=None) -> np.ndarray:
    """Feature vectors of gap-free segments ``Z`` (n_segments, samples) driven at ``speeds``
    (``_pre``: ``_spectra(Z)`` and the high-pass gain, when the caller has them)."""
    from scipy import fft as sfft

    nu, zc, spec = _pre[0] if _pre is not None else _spectra(Z, s.dx)
    gain = _pre[1] if _pre is not None else _highpass_gain(nu, speeds, s)
    n = zc.shape[1]
    _nu, A, W = _bin_matrices(n, s)
    w = np.hanning(n)
    psd = _power(spec) * (2 * s.dx / np.sum(w ** 2)) / np.maximum(gain * gain, 1e-6)
    bins = np.log10(psd @ A + 1e-18) @ W.T
    inside = np.flatnonzero((nu >= s.band_lo) & (nu <= s.band_hi))
    band = np.zeros((zc.shape[0], nu.size), complex)  # the band alone, the high-pass undone
    band[:, inside] = sfft.rfft(zc, axis=1)[:, inside] / np.maximum(gain[:, inside], 1e-3)
    zb = sfft.irfft(band, n, axis=1)
    z2 = zb * zb
    ms = np.mean(z2, axis=1)
    rms = np.sqrt(ms) + 1e-12
    dz = zb[:, 1:] - zb[:, :-1]
    slope = np.sqrt(np.mean(dz * dz, axis=1)) / s.dx + 1e-12
    r2 = rms * rms
    kurt = np.mean(z2 * z2, axis=1) / (r2 * r2)
    crest = np.max(np.abs(zb), axis=1) / rms
    return np.column_stack([bins, np.log10(rms), np.log10(slope), kurt, crest])


def _band_matrix(nu: np.ndarray, s: FeatureSettings) -> np.ndarray:
    """(lines, coherence bands) indicator: which periodogram lines each band sums."""
    bands = coherence_bands(s)
    M = np.zeros((nu.size, len(bands)))
    for k, (lo, hi) in enumerate(bands):
        M[(nu >= lo) & (nu < hi), k] = 1.0
    return M


def coherence_batch(ZL: np.ndarray, ZR: np.ndarray, speeds: np.ndarray, s: FeatureSettings,
                    _pre=None) -> np.ndarray:
    """In-phase left-right coherence per ``coherence_bands`` of segments ``ZL``, ``ZR``
    (n_segments, samples) driven at ``speeds``; 0 in a band the speed does not resolve
    (``_pre``: both wheels' ``_spectra``, when the caller has them)."""
    (nu, _zl, A), (_nu, _zr, B) = _pre if _pre is not None else (_spectra(ZL, s.dx), _spectra(ZR, s.dx))
    M = _band_matrix(nu, s)
    cross = A.real * B.real + A.imag * B.imag  # Re L R*, per line
    pa, pb = _power(A), _power(B)
    if s.coherence_layout == 2:  # each segment's lines up to what its speed resolves
        seen = (nu[None, :] <= resolved_limit(s, speeds)[:, None]) | (nu[None, :] <= s.band_hi)
        cross, pa, pb = cross * seen, pa * seen, pb * seen
    rho = (cross @ M) / np.maximum(np.sqrt((pa @ M) * (pb @ M)), 1e-300)
    return np.where(band_used(s, speeds) & (M.sum(axis=0) > 0)[None, :], rho, 0.0)


def coherence_columns(s: FeatureSettings) -> slice:
    """Where a feature vector holds its coherence bands (after the bins and the statistics)."""
    first = bins_for(s) + len(STAT_NAMES)
    return slice(first, first + (len(coherence_bands(s)) if s.coherence else 0))


def mask_unresolved(X: np.ndarray, speeds: np.ndarray, s: FeatureSettings, factor: float) -> np.ndarray:
    """``X`` as if each segment had been driven ``factor`` times faster: the coherence bands that
    speed would not resolve read 0 (training's speed augmentation); other features unchanged."""
    X = np.array(X, float, copy=True)
    if not s.coherence:
        return X
    cols = coherence_columns(s)
    X[:, cols] = np.where(band_used(s, np.asarray(speeds, float) * factor), X[:, cols], 0.0)
    return X


def with_gain(X: np.ndarray, s: FeatureSettings, gain_db: np.ndarray) -> np.ndarray:
    """``X`` as the same roads measured through a chain ``gain_db`` (per segment) louder: a gain
    ``g`` multiplies the profile, so the log10 PSD bins move by ``g / 10``, log10 rms and log10
    slope rms by ``g / 20``; kurtosis, crest factor and coherence do not depend on it."""
    X = np.array(X, float, copy=True)
    g = np.asarray(gain_db, float).reshape(-1)
    nb = bins_for(s)
    X[:, :nb] += g[:, None] / 10.0
    X[:, nb: nb + 2] += g[:, None] / 20.0
    return X


def level_copies(X: np.ndarray, s: FeatureSettings, sd_db: float, n: int = 1, seed: int = 0) -> list[np.ndarray]:
    """Training's level augmentation: ``n`` copies of ``X``, each segment through a gain drawn from
    ``N(0, sd_db)`` dB (:func:`with_gain`).  A vehicle's chain from road to feature has a gain
    nobody is told: the accelerometer's sensitivity, its mounting, and above all the tyre and
    unsprung mass the profile's inverse quarter car assumes (the preset's, not this car's), so
    the same road reads louder on one car than on another.  A classifier trained on three
    vehicles learns their three levels; copies at other gains teach it to rely on the spectrum's
    shape and the other features as well.  On ``bench_terrain_random.py``'s default set (fixed
    SVM, 12 folds) 1-6 dB raised held-out accuracy from 90.0 / 89.8 % to 90.9-92.6 % (held-out
    vehicles / speeds), the segments' own accuracy falling beyond 4 dB; 3 dB was chosen there,
    one copy as good as two or four and cheaper to train (the SVM's cost grows with the square
    of its rows).  The fresh set: 87.1 / 83.9 % without, 89.3-90.2 / 89.7-90.4 % with one copy.
    ``docs/benchmarks.md`` has the shipped chain's figures."""
    if sd_db <= 0 or n <= 0:
        return []
    rng = np.random.default_rng(seed)
    return [with_gain(X, s, rng.normal(0.0, sd_db, len(X))) for _ in range(n)]


def axle_pairs(channels: list[str]) -> list[tuple[int, int]]:
    """(left, right) positions in ``channels`` of the axles with both wheels (``*_fl``/``*_fr``,
    ``*_rl``/``*_rr``)."""
    pairs = []
    for left, right in (("_fl", "_fr"), ("_rl", "_rr")):
        li = [i for i, c in enumerate(channels) if c.endswith(left)]
        ri = [i for i, c in enumerate(channels) if c.endswith(right)]
        if li and ri:
            pairs.append((li[0], ri[0]))
    return pairs


def features(z: np.ndarray, speed: float, s: FeatureSettings) -> np.ndarray:
    """Feature vector of one gap-free segment driven at ``speed`` (m/s)."""
    return features_batch(z[None, :], np.array([speed]), s)[0]


def trip_segments(profile, s: FeatureSettings, z: np.ndarray | None = None, index: np.ndarray | None = None,
                  zs: list[np.ndarray] | None = None, pairs: list[tuple[int, int]] = (), mapper=None,
                  coherence_at: dict | None = None):
    """``(X, info)`` for every classifiable segment of a spatial profile; ``z``/``index``: the
    impulse-free profile and where its samples were in ``profile`` (default: as is); ``zs``:
    several wheels' impulse-free profiles on that axis instead of ``z`` (features averaged over
    the wheels; a segment is classified when every wheel's profile is finite there), ``pairs``
    their (left, right) axles for the coherence features; ``mapper``: a ``map`` to compute
    the blocks of segments with (``trip.analyse`` passes a thread pool's: the FFTs release the GIL).
    ``info`` rows: ``(t_start, t_end, x_start_m, x_end_m, speed, reason)`` with reason ``""``
    for a classified segment, or why not (``gap``, ``speed``).  ``coherence_at``: a dict whose
    keys are speed factors; each is given the coherence columns of the classified segments as
    if driven that many times faster (training's speed copies, from the same spectra)."""
    zs = list(zs) if zs is not None else [profile.z if z is None else z]
    index = np.arange(zs[0].size) if index is None else index
    if s.coherence and not pairs:
        raise ConfigError("terrain: the model's coherence features need a left and a right wheel accelerometer of "
                          "one axle (accel_z_fl and accel_z_fr, or accel_z_rl and accel_z_rr)")
    bounds = np.asarray(segment_bounds(zs[0].size, s), dtype=np.int64).reshape(-1, 2)
    if not len(bounds):
        return np.zeros((0, s.n_features)), []
    length = int(bounds[0, 1] - bounds[0, 0])
    starts = bounds[:, 0]
    # every segment at once: its mean speed (the same pairwise sum as np.mean of each slice),
    # whether any wheel has a gap in it (a running count of non-finite samples)
    v = np.mean(profile.v[index[starts[:, None] + np.arange(length)[None, :]]], axis=1)
    bad = np.zeros(zs[0].size + 1, np.int64)
    for z_ in zs:
        bad[1:] += np.cumsum(~np.isfinite(z_))
    gap = bad[bounds[:, 1]] > bad[starts]
    slow_or_fast = ~((v >= s.min_speed_mps) & (v <= s.max_speed_mps))
    reason = np.where(gap, "gap", np.where(slow_or_fast, "speed", ""))
    ia, ib = index[starts], index[bounds[:, 1] - 1]
    info = list(zip(profile.t[ia].tolist(), profile.t[ib].tolist(), profile.x[ia].tolist(), profile.x[ib].tolist(),
                    v.tolist(), reason.tolist()))
    sel = reason == ""
    factors = list(coherence_at) if coherence_at is not None and s.coherence else []
    if not sel.any():
        for f in factors:
            coherence_at[f] = np.zeros((0, len(coherence_bands(s))))
        return np.zeros((0, s.n_features)), info
    take = starts[sel][:, None] + np.arange(length)[None, :]
    v = v[sel]
    mapper = mapper or (lambda fn, items: [fn(i) for i in items])

    def coherence(vb: np.ndarray, spectra) -> np.ndarray:
        return np.mean([coherence_batch(None, None, vb, s, _pre=(spectra[i], spectra[j])) for i, j in pairs], axis=0)

    def block(rows: slice) -> tuple[np.ndarray, list[np.ndarray]]:
        """The features of segments ``rows`` (and their coherence at each factor's speed): per
        wheel once the segments' spectra, shared by the features and the coherence.  Every step
        is row by row, so blocks of segments (their arrays in cache) give what the whole set does."""
        tk, vb = take[rows], v[rows]
        spectra = [_spectra(z_[tk], s.dx) for z_ in zs]
        gain = _highpass_gain(spectra[0][0], vb, s)  # depends on the speeds only: the same for every wheel
        Xb = np.mean([features_batch(None, vb, s, _pre=(sp, gain)) for sp in spectra], axis=0)
        if s.coherence:
            Xb = np.column_stack([Xb, coherence(vb, spectra)])
        return Xb, [coherence(vb * f, spectra) for f in factors]

    out = mapper(block, [slice(a, a + SEGMENT_BLOCK) for a in range(0, v.size, SEGMENT_BLOCK)])
    for k, f in enumerate(factors):
        coherence_at[f] = np.vstack([o[1][k] for o in out])
    return np.vstack([o[0] for o in out]), info
