"""Quarter-car model and its inverse: road height from the unsprung (wheel-carrier)
acceleration (Ward and Iagnemma, equations 2 and 6; ALGORITHMS.md section 6.1).

Sprung mass ``m_s`` on the suspension ``K_s, B_s``; unsprung mass ``m_us`` on the tyre
``K_t, B_t``; road height ``y``::

    m_s  z_s'' = -K_s (z_s - z_u) - B_s (z_s' - z_u')
    m_us z_u'' =  K_s (z_s - z_u) + B_s (z_s' - z_u') - K_t (z_u - y) - B_t (z_u' - y')

With ``S(s) = m_s s^2 + B_s s + K_s`` and ``U(s) = m_us s^2 + (B_s + B_t) s + K_s + K_t``,
``Z_u / Y = (B_t s + K_t) S / (S U - (B_s s + K_s)^2)`` and the unsprung acceleration is
``s^2 Z_u``, so

    Y / A_u = D(s) / (s^2 (B_t s + K_t) S(s)),   D = S U - (B_s s + K_s)^2
      D = m_s m_us s^4 + (m_s B_s + m_s B_t + m_us B_s) s^3
          + (m_s K_s + m_s K_t + B_s B_t + m_us K_s) s^2 + (B_s K_t + B_t K_s) s + K_s K_t

(the standard result; the paper's extracted denominator has extra terms the derivation does
not produce).  Below about 1 Hz it is a double integrator, so drift has to go: the inverse
is applied in the frequency domain (exact response, no bilinear warping) times a zero-phase
4th-order high-pass ``|f|^4 / (|f|^4 + f_hp^4)`` (default 0.5 Hz), over each gap-free run,
with the run's mean (gravity and bias) removed and its first and last ``taper_s`` (3 s)
dropped: against a forward simulation the profile is exact to 0.1 % inside a run, but the
high-pass's transient spoils the first and last seconds.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from functools import lru_cache

import numpy as np
from scipy import fft as sfft

from ..dsp.runs import true_runs


@dataclass(frozen=True)
class QuarterCar:
    sprung_kg: float
    unsprung_kg: float
    spring_npm: float
    damper_nspm: float
    tyre_npm: float
    tyre_damping_nspm: float

    def as_dict(self) -> dict:
        return asdict(self)

    def inverse_response(self, f_hz: np.ndarray) -> np.ndarray:
        """``Y / A_u`` at frequencies ``f_hz`` (complex; inf at 0)."""
        ms, mu, ks, bs, kt, bt = (self.sprung_kg, self.unsprung_kg, self.spring_npm, self.damper_nspm,
                                  self.tyre_npm, self.tyre_damping_nspm)
        s = 2j * np.pi * np.asarray(f_hz, float)
        S = ms * s ** 2 + bs * s + ks
        U = mu * s ** 2 + (bs + bt) * s + ks + kt
        D = S * U - (bs * s + ks) ** 2
        with np.errstate(divide="ignore", invalid="ignore"):
            return D / (s ** 2 * (bt * s + kt) * S)


def road_profile(accel: np.ndarray, fs_hz: float, qc: QuarterCar, highpass_hz: float = 0.5,
                 taper_s: float = 3.0) -> np.ndarray:
    """Road height [m] under the wheel from its vertical acceleration [m/s^2] (gravity
    included or not): per gap-free run, mean removed, inverse quarter car times the high-pass.
    The first and last ``taper_s`` of each run are NaN (the filter's edge effects)."""
    a = np.asarray(accel, float)
    out = np.full(a.shape, np.nan)
    ok = np.isfinite(a)
    cut = int(round(taper_s * fs_hz))
    for s0, s1 in true_runs(ok):
        n = s1 - s0
        if n <= 2 * cut + 8:
            continue
        seg = a[s0:s1] - a[s0:s1].mean()
        nfft = sfft.next_fast_len(n + 2 * cut, real=True)  # zero padding: no wrap-around
        H = _response(qc, nfft, float(fs_hz), float(highpass_hz))
        y = sfft.irfft(sfft.rfft(seg, nfft) * H, nfft)[:n]
        y[:cut] = np.nan
        y[n - cut:] = np.nan
        out[s0:s1] = y
    return out


@lru_cache(maxsize=8)
def _response(qc: QuarterCar, nfft: int, fs_hz: float, highpass_hz: float) -> np.ndarray:
    """Inverse quarter car times the high-pass on the rfft grid (the same for every wheel of a trip)."""
    f = np.fft.rfftfreq(nfft, 1.0 / fs_hz)
    H = np.zeros(f.size, complex)
    H[1:] = qc.inverse_response(f[1:]) * f[1:] ** 4 / (f[1:] ** 4 + highpass_hz ** 4)
    H.setflags(write=False)
    return H


def highpass(x: np.ndarray, fs_hz: float, highpass_hz: float = 0.5) -> np.ndarray:
    """The same zero-phase high-pass alone (what the profile is compared against)."""
    n = x.size
    nfft = 1 << int(np.ceil(np.log2(2 * n)))
    f = np.fft.rfftfreq(nfft, 1.0 / fs_hz)
    H = f ** 4 / (f ** 4 + highpass_hz ** 4)
    return np.fft.irfft(np.fft.rfft(x - x.mean(), nfft) * H, nfft)[:n]
