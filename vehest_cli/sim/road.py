"""Road profiles in the spatial domain: ISO 8608 classes, terrain types, impulse events.

ISO 8608 displacement PSD: ``Gd(n) = Gd(n0) (n / n0)^-w`` with ``n0 = 0.1 cycles/m``,
``w = 2``; class A..E geometric means ``Gd(n0) = 16, 64, 256, 1024, 4096 x 1e-6 m^3``.
A track of length L sampled at ``dx`` is the sum of cosines of random phase with
amplitudes ``A_k = sqrt(2 Gd(n_k) dn)``, ``dn = 1/L`` (made with one inverse FFT), so its
PSD is ``Gd`` by construction.  Left and right tracks share their long waves: the right
track's coefficients are ``rho(n) X_L + sqrt(1 - rho^2) X_indep`` with coherence
``rho(n) = exp(-n / 0.25)`` (a common choice for two wheel tracks 1.5 m apart).

Terrain types (each a distinct vibration signature, for the terrain classifier):

========================  ==============================================================
``smooth_asphalt``        class A
``rough_asphalt``         class B-C plus transverse cracks (narrow dips every 2-8 m)
``gravel``                class C plus loose-stone texture (flatter spectrum, w = 1, above 2 cycles/m)
``brick``                 class B plus block joints every 0.1-0.2 m (spectral lines near 6 cycles/m)
``dirt_road``             class D with steeper long waves (w = 2.3) and ruts
``grass``                 class C, w = 1.5, soft ground (kept out of training: ``unknown``)
========================  ==============================================================

Impulse events: ``pothole`` (negative half cosine, 3-7 cm deep, 0.3-0.9 m long),
``speed_bump`` (half sine, 7-10 cm high, 0.4-3.7 m long), ``rail_crossing`` (two flangeway
gaps 1.435 m apart with raised plates), ``bump`` (a large half sine, height and length given,
e.g. the 30 cm bump of the sprung-mass paper).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

N0 = 0.1  # cycles/m
ISO_CLASSES = {"A": 16e-6, "B": 64e-6, "C": 256e-6, "D": 1024e-6, "E": 4096e-6, "F": 16384e-6}
TERRAINS = ("smooth_asphalt", "rough_asphalt", "gravel", "brick", "dirt_road", "grass")
N_MIN, N_MAX = 0.01, 25.0  # cycles/m generated


def iso8608_psd(n: np.ndarray, gd_n0: float, w: float = 2.0) -> np.ndarray:
    """ISO 8608 displacement PSD [m^3] at spatial frequencies ``n`` [cycles/m]."""
    n = np.asarray(n, float)
    out = np.zeros_like(n)
    band = (n >= N_MIN) & (n <= N_MAX)
    out[band] = gd_n0 * (n[band] / N0) ** (-w)
    return out


def tracks_from_psd(psd, length_m: float, dx: float, rng, coherence_n: float = 0.25):
    """Left and right profiles [m] of a PSD function ``psd(n)``, correlated at long waves."""
    n_pts = int(round(length_m / dx))
    n_pts += n_pts % 2
    freqs = np.fft.rfftfreq(n_pts, dx)
    dn = 1.0 / (n_pts * dx)
    amp = np.sqrt(2.0 * psd(freqs) * dn) * n_pts / 2
    left = amp * np.exp(2j * np.pi * rng.random(freqs.size))
    indep = amp * np.exp(2j * np.pi * rng.random(freqs.size))
    rho = np.exp(-freqs / coherence_n)
    right = rho * left + np.sqrt(1 - rho ** 2) * indep
    return np.fft.irfft(left, n_pts), np.fft.irfft(right, n_pts)


@dataclass
class TerrainSpec:
    gd_n0: float
    w: float = 2.0
    texture_gd: float = 0.0  # flatter texture component: Gd at 2 cycles/m, slope -1
    joints_m: tuple[float, float] | None = None  # brick joints spacing range
    joint_depth_m: float = 0.0
    cracks_m: tuple[float, float] | None = None  # crack spacing range
    crack_depth_m: float = 0.0
    ruts_depth_m: float = 0.0
    texture_n: float = 2.0  # cycles/m where the texture begins (smaller stones: higher)


TERRAIN_SPECS = {
    "smooth_asphalt": TerrainSpec(gd_n0=12e-6),
    "rough_asphalt": TerrainSpec(gd_n0=110e-6, cracks_m=(2.0, 8.0), crack_depth_m=0.008),
    "gravel": TerrainSpec(gd_n0=256e-6, texture_gd=4e-6),
    "brick": TerrainSpec(gd_n0=48e-6, joints_m=(0.10, 0.20), joint_depth_m=0.004),
    "dirt_road": TerrainSpec(gd_n0=900e-6, w=2.3, ruts_depth_m=0.015),
    "grass": TerrainSpec(gd_n0=300e-6, w=1.5),
}


# Terrain families (issue 17): each class a range, not one parameter set.  Per segment the
# roughness level is drawn log-uniformly within the class's ISO 8608 range, the waviness, the
# aggregate size (where gravel's texture begins), the cobble pitch and joint depth, the crack
# spacing and depth and the rut depth each from their own range.
FAMILIES = {
    "smooth_asphalt": {"gd_n0": (6e-6, 30e-6), "w": (1.8, 2.2)},
    "rough_asphalt": {"gd_n0": (60e-6, 250e-6), "w": (1.8, 2.2), "crack_lo": (1.5, 3.0), "crack_hi": (5.0, 10.0),
                      "crack_depth_m": (0.004, 0.012)},
    "gravel": {"gd_n0": (150e-6, 500e-6), "w": (1.8, 2.2), "texture_gd": (2e-6, 8e-6), "texture_n": (1.2, 3.0)},
    "brick": {"gd_n0": (30e-6, 100e-6), "w": (1.8, 2.2), "pitch_m": (0.08, 0.25), "joint_depth_m": (0.002, 0.006)},
    "dirt_road": {"gd_n0": (500e-6, 2000e-6), "w": (2.1, 2.5), "ruts_depth_m": (0.005, 0.025)},
    "grass": {"gd_n0": (150e-6, 600e-6), "w": (1.3, 1.7)},
}
PATCHES = {"smooth_asphalt": "rough_asphalt", "rough_asphalt": "smooth_asphalt", "gravel": "dirt_road",
           "brick": "rough_asphalt", "dirt_road": "gravel", "grass": "dirt_road"}  # what a patch of each is


def family_spec(terrain: str, rng) -> TerrainSpec:
    """One member of a terrain's family (:data:`FAMILIES`)."""
    f = FAMILIES[terrain]

    def u(key):
        lo, hi = f[key]
        return float(rng.uniform(lo, hi))

    lo, hi = f["gd_n0"]
    spec = TerrainSpec(gd_n0=float(np.exp(rng.uniform(np.log(lo), np.log(hi)))), w=u("w"))
    if "crack_lo" in f:
        spec.cracks_m, spec.crack_depth_m = (u("crack_lo"), u("crack_hi")), u("crack_depth_m")
    if "texture_gd" in f:
        spec.texture_gd, spec.texture_n = u("texture_gd"), u("texture_n")
    if "pitch_m" in f:
        pitch = u("pitch_m")
        spec.joints_m, spec.joint_depth_m = (0.8 * pitch, 1.2 * pitch), u("joint_depth_m")
    if "ruts_depth_m" in f:
        spec.ruts_depth_m = u("ruts_depth_m")
    return spec


def terrain_profile(terrain: str, length_m: float, dx: float, rng,
                    spec: TerrainSpec | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Left and right tracks of one terrain type (its nominal parameters, or ``spec``)."""
    if terrain not in TERRAIN_SPECS:
        raise KeyError(f"unknown terrain '{terrain}' (known: {', '.join(TERRAIN_SPECS)})")
    spec = spec or TERRAIN_SPECS[terrain]

    def psd(n):
        out = iso8608_psd(n, spec.gd_n0, spec.w)
        if spec.texture_gd:
            hi = n >= spec.texture_n
            out[hi] += spec.texture_gd * (n[hi] / 2.0) ** -1.0
        return out

    left, right = tracks_from_psd(psd, length_m, dx, rng)
    x = np.arange(left.size) * dx
    for track in (left, right):
        if spec.cracks_m:
            pos = _spaced(rng, length_m, *spec.cracks_m)
            for p in pos:
                sel = np.abs(x - p) < 0.02
                track[sel] -= spec.crack_depth_m * rng.uniform(0.5, 1.0)
        if spec.ruts_depth_m:
            track += spec.ruts_depth_m * np.sin(2 * np.pi * x / rng.uniform(15, 30)) ** 2
    if spec.joints_m:  # block joints run across both tracks
        pos = _spaced(rng, length_m, *spec.joints_m)
        idx = np.clip(np.round(pos / dx).astype(int), 0, x.size - 1)
        for track in (left, right):
            dip = np.zeros_like(track)
            dip[idx] = -spec.joint_depth_m
            width = max(1, int(round(0.015 / dx)))
            dip = np.convolve(dip, np.ones(width), mode="same") / 1.0
            track += np.maximum(dip, -spec.joint_depth_m)
    return left, right


def _spaced(rng, length: float, lo: float, hi: float) -> np.ndarray:
    gaps = rng.uniform(lo, hi, int(length / lo) + 2)
    pos = np.cumsum(gaps)
    return pos[pos < length]


@dataclass
class Impulse:
    kind: str
    x_m: float
    height_m: float
    length_m: float
    sides: str = "both"  # both | left | right

    def shape(self, x: np.ndarray) -> np.ndarray:
        u = (x - self.x_m) / self.length_m
        inside = (u >= 0) & (u <= 1)
        out = np.zeros_like(x)
        if self.kind == "rail_crossing":
            for off in (0.0, 1.435):
                gap = np.abs(x - self.x_m - off) < 0.03
                plate = (np.abs(x - self.x_m - off) < 0.35) & ~gap
                out[plate] += 0.008
                out[gap] -= self.height_m
            return out
        if self.kind == "pothole":
            out[inside] = -self.height_m * 0.5 * (1 - np.cos(2 * np.pi * u[inside]))
            return out
        out[inside] = self.height_m * np.sin(np.pi * u[inside])  # speed_bump, bump
        return out

    def severity(self) -> float:
        """Peak height change [m] (what the wheel sees)."""
        return float(self.height_m)


IMPULSE_DEFAULTS = {
    "pothole": {"height_m": (0.03, 0.07), "length_m": (0.3, 0.9), "sides": "one"},
    "speed_bump": {"height_m": (0.07, 0.10), "length_m": (0.4, 3.7), "sides": "both"},
    "rail_crossing": {"height_m": (0.02, 0.03), "length_m": (1.5, 1.5), "sides": "both"},
    "bump": {"height_m": (0.30, 0.30), "length_m": (3.0, 3.0), "sides": "both"},
}


def make_impulse(kind: str, x_m: float, rng, height_m: float | None = None, length_m: float | None = None,
                 sides: str | None = None) -> Impulse:
    if kind not in IMPULSE_DEFAULTS:
        raise KeyError(f"unknown event '{kind}' (known: {', '.join(IMPULSE_DEFAULTS)})")
    d = IMPULSE_DEFAULTS[kind]
    h = height_m if height_m is not None else rng.uniform(*d["height_m"])
    ln = length_m if length_m is not None else rng.uniform(*d["length_m"])
    sd = sides or d["sides"]
    if sd == "one":
        sd = "left" if rng.random() < 0.5 else "right"
    return Impulse(kind, float(x_m), float(h), float(ln), sd)


@dataclass
class Road:
    """Both tracks along distance, with what is where (the ground truth)."""

    dx: float
    left: np.ndarray
    right: np.ndarray
    segments: list[dict] = field(default_factory=list)  # {x_start_m, x_end_m, label}
    impulses: list[Impulse] = field(default_factory=list)

    @property
    def length_m(self) -> float:
        return self.left.size * self.dx

    def heights(self, x: np.ndarray, patch_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Track heights at distances ``x``, averaged over a contact patch of ``patch_m``."""
        left, right = self.left, self.right
        if patch_m > self.dx:
            w = max(1, int(round(patch_m / self.dx)))
            kernel = np.ones(w) / w
            left = np.convolve(left, kernel, mode="same")
            right = np.convolve(right, kernel, mode="same")
        grid = np.arange(left.size) * self.dx
        xc = np.clip(x, 0, grid[-1])
        return np.interp(xc, grid, left), np.interp(xc, grid, right)


def build_road(route: list[dict], dx: float, rng, blend_m: float = 1.0, events: list[Impulse] = (),
               families: bool = False) -> Road:
    """Concatenate terrain segments ``[{terrain, length_m}]`` with 1 m cross-fades, add events.
    ``families``: each segment a member of its terrain's family (:func:`family_spec`), with,
    on a third of the segments, a patch of 5-15 % of its length of the surface that is usually
    found beside it (:data:`PATCHES`; the segment keeps its label)."""
    lefts, rights, segments = [], [], []
    x0 = 0.0
    for seg in route:
        spec = family_spec(seg["terrain"], rng) if families else None
        L, R = terrain_profile(seg["terrain"], seg["length_m"] + blend_m, dx, rng, spec)
        if families and rng.random() < 1 / 3 and seg["length_m"] > 20:
            n_patch = int(rng.uniform(0.05, 0.15) * seg["length_m"] / dx)
            other = PATCHES[seg["terrain"]]
            pl, pr = terrain_profile(other, n_patch * dx, dx, rng, family_spec(other, rng))
            at = int(rng.uniform(0.1, 0.9) * (L.size - n_patch))
            L[at:at + pl.size] = pl[: L.size - at] - pl.mean() + L[at:at + pl.size].mean()
            R[at:at + pr.size] = pr[: R.size - at] - pr.mean() + R[at:at + pr.size].mean()
        L -= L.mean()
        R -= R.mean()
        if lefts:
            nb = int(round(blend_m / dx))
            fade = np.linspace(0, 1, nb)
            lefts[-1][-nb:] = lefts[-1][-nb:] * (1 - fade) + L[:nb] * fade
            rights[-1][-nb:] = rights[-1][-nb:] * (1 - fade) + R[:nb] * fade
            L, R = L[nb:], R[nb:]
        else:
            L, R = L[: int(round(seg["length_m"] / dx))], R[: int(round(seg["length_m"] / dx))]
        lefts.append(L)
        rights.append(R)
        segments.append({"x_start_m": x0, "x_end_m": x0 + seg["length_m"], "label": seg["terrain"]})
        x0 += seg["length_m"]
    left, right = np.concatenate(lefts), np.concatenate(rights)
    xs = np.arange(left.size) * dx
    for ev in events:
        bump = ev.shape(xs)
        if ev.sides in ("both", "left"):
            left += bump
        if ev.sides in ("both", "right"):
            right += bump
    return Road(dx, left, right, segments, list(events))
