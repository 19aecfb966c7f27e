"""How separable are the terrain families themselves?  The shipped features and classifier on
the *true* road profiles: no vehicle, no accelerometer, no inverse quarter car.

    python benchmarks/bench_terrain_ceiling.py [--patches 12]
    python benchmarks/bench_terrain_ceiling.py --last --speed 25 --layout 1   # one row, all at 25 m/s

``--speed``: every patch driven at that speed (by default 15 m/s), which decides the coherence
bands a segment has (``features.band_used``): a 500 Hz accelerometer resolves less of the road's
short waves the faster the car goes.  ``--layout``: the coherence layout (default the shipped
one), ``--last``: only the last row.  The speed copies here are ``features.mask_unresolved``'s
(from the feature vector: the copies' speeds are not the features' own by default), not
train-terrain's, which are computed from each segment's spectra at the faster speed.

Each of three road-realisation seeds draws ``--patches`` 140 m patches of each trained terrain
from its family (``sim/road.py`` ``family_spec``, as the randomised benchmark's trips do); the
classifier is trained on two seeds' patches (grouped cross-validation by seed) and scored on
the third, each seed in turn.  Rows add, one at a time, what the simulator's trips have on the
road side: the tyre's contact patch (a 0.16 m moving average, ``Road.heights``), the mixed
patches (a third of them hold 5-15 % of a neighbouring surface, ``build_road``), and the
shipped training copies (speed and level augmentation).  What remains between this ceiling
and ``bench_terrain_random.py``'s figures is the measurement chain: the vehicle, its sensors,
the speed and the inverse; ``bench_terrain_random.py --variant`` takes parts of that chain
out one at a time.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

TRAINED = ("smooth_asphalt", "rough_asphalt", "gravel", "brick", "dirt_road")
SEEDS = 3
DX = 0.02
PATCH_LENGTH_M = 140.0
SPEEDS = (4.0, 9.0, 16.0, 25.0)  # what the level and speed copies are drawn for, as in training
CONTACT_PATCH_M = 0.16


def patch(terrain: str, rng, contact_m: float, mixed: bool) -> tuple[np.ndarray, np.ndarray]:
    """Left and right true tracks of one patch of ``terrain``'s family."""
    from vehest_cli.sim.road import PATCHES, family_spec, terrain_profile

    left, right = terrain_profile(terrain, PATCH_LENGTH_M, DX, rng, family_spec(terrain, rng))
    if mixed and rng.random() < 1 / 3:  # as build_road does with families
        n_patch = int(rng.uniform(0.05, 0.15) * PATCH_LENGTH_M / DX)
        other = PATCHES[terrain]
        pl, pr = terrain_profile(other, n_patch * DX, DX, rng, family_spec(other, rng))
        at = int(rng.uniform(0.1, 0.9) * (left.size - n_patch))
        for track, p in ((left, pl), (right, pr)):
            track[at:at + p.size] = p[: track.size - at] - p.mean() + track[at:at + p.size].mean()
    if contact_m > DX:
        w = max(1, int(round(contact_m / DX)))
        left, right = (np.convolve(t, np.ones(w) / w, mode="same") for t in (left, right))
    return left, right


def segments(left: np.ndarray, right: np.ndarray, fs, speed_mps: float) -> np.ndarray:
    """The shipped features of every 8 m segment of a patch (both tracks, their coherence)."""
    from vehest_cli.terrain.features import trip_segments
    from vehest_cli.terrain.spatial import SpatialProfile

    x = np.arange(left.size) * DX
    # the speed decides which coherence bands are used (the high-pass is off here)
    v = np.full(left.size, speed_mps)
    X, _ = trip_segments(SpatialProfile(x, left, x / speed_mps, v, DX), fs, zs=[left, right], pairs=[(0, 1)])
    return X


def run(n_patches: int, contact_m: float, mixed: bool, copies: bool, speed_mps: float | None = None,
        layout: int | None = None) -> dict:
    """``speed_mps``: every patch driven at it (its copies too); default 15 m/s, the copies drawn for
    ``SPEEDS`` in turn.  ``layout``: the coherence layout (default the shipped one)."""
    from vehest_cli.terrain.classifier import label, train
    from vehest_cli.terrain.continuity import smooth
    from vehest_cli.terrain.features import FeatureSettings, band_for
    from vehest_cli.terrain.model import usable_hz
    from vehest_cli.terrain.settings import TrainSettings
    from vehest_cli.terrain.training import training_copies

    ts = TrainSettings()
    lo, hi = band_for(usable_hz(500.0, 500.0, 0.35), ts.max_speed_mps, ts.segment_m)
    fs = FeatureSettings(ts.segment_m, 0.0, DX, 12, lo, hi, 2.0, ts.max_speed_mps, highpass_hz=1e-3, coherence=True,
                         coherence_layout=ts.coherence_layout if layout is None else layout)
    data = []  # (seed, class, patch index, X)
    for seed in range(SEEDS):
        rng = np.random.default_rng(1000 + seed)
        for k in range(n_patches):
            for c in TRAINED:
                data.append((seed, c, k, segments(*patch(c, rng, contact_m, mixed), fs, speed_mps or 15.0)))
    each, prior, whole = [], [], []
    for held in range(SEEDS):
        tr = [d for d in data if d[0] != held]
        X = np.vstack([d[3] for d in tr])
        y = np.concatenate([[d[1]] * len(d[3]) for d in tr])
        g = np.concatenate([[d[0]] * len(d[3]) for d in tr])
        extra, n_speed = [], None
        if copies:
            v = np.concatenate([[speed_mps or SPEEDS[d[2] % len(SPEEDS)]] * len(d[3]) for d in tr])
            extra, n_speed = training_copies(X, v, fs, ts.speed_augment, ts.level_augment_db, ts.level_copies)
        gated, _search, _p, _n = train(X, y, g, 10, 5, novelty_quantile=None, threshold=0.65, copies=extra,
                                       gate_copies=n_speed)
        for _s, c, _k, Xp in (d for d in data if d[0] == held):
            P = gated.predict_proba(Xp)
            own, _ = label(P, gated.classes_, 0.65, None)
            along = np.arange(len(Xp)) * ts.segment_m
            chained, _ = label(smooth(P, along, np.zeros(len(Xp), int), ts.change_m), gated.classes_, 0.65, None)
            each += [(c, p) for p in own]
            prior += [(c, p) for p in chained]
            whole.append((c, gated.classes_[int(np.argmax(P.mean(axis=0)))]))

    def score(pairs):
        t = np.array([a for a, _ in pairs])
        p = np.array([b for _, b in pairs])
        return 100 * float(np.mean(t == p)), {c: 100 * float(np.mean(p[t == c] == c)) for c in TRAINED}

    return {"each": score(each), "prior": score(prior), "patch": score(whole)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--patches", type=int, default=12, help="patches per class and seed")
    ap.add_argument("--speed", type=float, help="drive every patch at this speed [m/s] (default 15 m/s, the copies "
                    "as in training; the speed decides which coherence bands a segment has)")
    ap.add_argument("--layout", type=int, choices=(1, 2), help="coherence layout (default the shipped one)")
    ap.add_argument("--last", action="store_true", help="only the last row (the road side as the trips have it)")
    a = ap.parse_args()
    rows = [("true profiles", 0.0, False, False),
            (f"+ contact patch {CONTACT_PATCH_M} m", CONTACT_PATCH_M, False, False),
            ("+ mixed patches", CONTACT_PATCH_M, True, False),
            ("+ training copies (speed, level), as shipped", CONTACT_PATCH_M, True, True)]
    from vehest_cli.terrain.settings import TrainSettings

    layout = a.layout or TrainSettings().coherence_layout
    print(f"{a.patches} patches of {PATCH_LENGTH_M:g} m per class and seed, {SEEDS} seeds, each held out in turn; "
          f"{f'every patch at {a.speed:g} m/s' if a.speed else '15 m/s'}, coherence layout {layout}\n")
    print("| road side | each segment | worst class | with the continuity prior | worst class | whole patch |")
    print("|---|---:|---|---:|---|---:|")
    for name, contact, mixed, copies in rows[-1:] if a.last else rows:
        t0 = time.perf_counter()
        r = run(a.patches, contact, mixed, copies, a.speed, a.layout)
        cells = []
        for key in ("each", "prior"):
            total, per = r[key]
            worst = min(per, key=per.get)
            cells += [f"{total:.1f} %", f"{worst} {per[worst]:.0f} %"]
        print(f"| {name} | " + " | ".join(cells) + f" | {r['patch'][0]:.1f} % |  ({time.perf_counter() - t0:.0f} s)",
              flush=True)


if __name__ == "__main__":
    main()
