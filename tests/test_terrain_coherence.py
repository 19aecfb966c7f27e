"""Left-right coherence features, speed augmentation and grouped cross-validation (issue 17):
the coherence against tracks whose answer is known (one track twice, a mirrored track,
independent tracks), the simulator's joints against its cracks, the augmentation against the
features recomputed at the faster speed, and folds that hold whole groups out."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from vehest_cli.terrain.features import (FeatureSettings, axle_pairs, bins_for, coherence_bands, coherence_batch,
                                         mask_unresolved, STAT_NAMES)

from .conftest import DEFAULT_CONFIG, REPO

S = FeatureSettings(segment_m=8.0, band_lo=0.25, band_hi=5.3, coherence=True)  # 175 Hz up to 33 m/s


def _tracks(n_seg: int, rng, samples: int = 400) -> np.ndarray:
    return np.cumsum(rng.standard_normal((n_seg, samples)), axis=1) * 1e-3  # a rough, red road


def test_one_track_twice_is_coherent_a_mirrored_one_anti_and_independent_tracks_are_not():
    rng = np.random.default_rng(1)
    Z = _tracks(200, rng)
    v = np.full(200, 5.0)  # slow enough to resolve every band
    assert np.allclose(coherence_batch(Z, Z, v, S), 1.0)
    assert np.allclose(coherence_batch(Z, -Z, v, S), -1.0)
    indep = coherence_batch(Z, _tracks(200, rng), v, S)
    # each band's estimate from a few periodogram lines scatters about 0; the mean is 0
    assert np.all(np.abs(indep.mean(axis=0)) < 0.1) and np.all(np.abs(indep) <= 1.0 + 1e-12)


def test_a_band_the_speed_does_not_resolve_reads_zero_and_augmentation_equals_driving_faster():
    rng = np.random.default_rng(2)
    Z = _tracks(50, rng)
    v = rng.uniform(3.0, 30.0, 50)
    C = coherence_batch(Z, Z, v, S)
    tops = np.array([hi for _lo, hi in coherence_bands(S)])
    resolved = S.usable_hz / v[:, None] >= tops[None, :]
    assert np.array_equal(C != 0, resolved) and (~resolved).any() and resolved.any()
    first = bins_for(S) + len(STAT_NAMES)
    X = np.column_stack([rng.standard_normal((50, first)), C])
    for factor in (1.5, 2.5):
        Xm = mask_unresolved(X, v, S, factor)
        assert np.array_equal(Xm[:, :first], X[:, :first])  # only the coherence columns change
        assert np.allclose(Xm[:, first:], coherence_batch(Z, Z, v * factor, S))


def _split_tracks(n_seg: int, rng, f0_cpm: float, samples: int = 400,
                  dx: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
    """Two tracks with the same spectral lines below ``f0_cpm`` and independent ones above."""
    nu = np.fft.rfftfreq(samples, dx)
    shape = (n_seg, nu.size)
    common = rng.standard_normal(shape) + 1j * rng.standard_normal(shape)
    other = rng.standard_normal(shape) + 1j * rng.standard_normal(shape)
    amp = 1.0 / np.maximum(nu, 0.1)  # a red road
    left = common * amp
    right = np.where(nu[None, :] < f0_cpm, common, other) * amp
    return np.fft.irfft(left, samples, axis=1), np.fft.irfft(right, samples, axis=1)


def test_layout_2_uses_a_band_above_the_fixed_one_as_far_as_the_speed_resolves_it():
    """Tracks coherent up to 6.5 cycles/m and independent above: in layout 2's 5.3-7.5 band a
    segment whose speed resolves only up to 6.3 cycles/m reads the coherent lines alone (1),
    one that resolves it all reads a mixture (well under 1); layout 1's 5.3-10.6 band reads 0 at
    that speed (unresolved)."""
    rng = np.random.default_rng(4)
    L, R = _split_tracks(60, rng, 6.5)
    s2 = FeatureSettings(segment_m=8.0, band_lo=0.25, band_hi=5.3, coherence=True, coherence_layout=2)
    bands = coherence_bands(s2)
    k = next(i for i, (lo, _hi) in enumerate(bands) if abs(lo - 5.3) < 1e-9)
    assert bands[k][1] == pytest.approx(5.3 * np.sqrt(2)) and bands[k - 1] == pytest.approx((5.3 / np.sqrt(2), 5.3))
    fast = np.full(60, s2.usable_hz / 6.3)
    slow = np.full(60, 5.0)
    assert np.allclose(coherence_batch(L, R, fast, s2)[:, k], 1.0)
    mixed = coherence_batch(L, R, slow, s2)[:, k]
    assert np.all(mixed < 0.9) and np.mean(mixed) > 0.2
    # every band inside the fixed one is used at any speed; one whose lower edge the speed does not
    # resolve by PARTIAL reads 0, layout 1's whole-band rule at that speed too
    too_fast = coherence_batch(L, R, np.full(60, s2.usable_hz / 5.5), s2)
    assert np.allclose(too_fast[:, k], 0.0) and np.all(too_fast[:, :k] != 0.0)
    s1 = FeatureSettings(segment_m=8.0, band_lo=0.25, band_hi=5.3, coherence=True)
    k1 = next(i for i, (lo, _hi) in enumerate(coherence_bands(s1)) if abs(lo - 5.3) < 1e-9)
    assert np.allclose(coherence_batch(L, R, fast, s1)[:, k1], 0.0)
    # the speed copies zero exactly the bands the faster speed leaves unused
    first = bins_for(s2) + len(STAT_NAMES)
    X = np.column_stack([rng.standard_normal((60, first)), coherence_batch(L, R, slow, s2)])
    for factor in (1.5, 2.5, 6.0):
        Xm = mask_unresolved(X, slow, s2, factor)
        faster = coherence_batch(L, R, slow * factor, s2)
        assert np.array_equal(Xm[:, first:] == 0, faster == 0)
        assert np.array_equal(Xm[:, :first], X[:, :first])


def test_the_simulators_brick_joints_are_coherent_and_its_asphalt_cracks_are_not():
    """The physical claim the features rest on, on roads the simulator draws: joints run across
    the lane, cracks and random roughness do not."""
    from vehest_cli.sim.road import family_spec, terrain_profile
    from vehest_cli.terrain.features import segment_bounds

    rng = np.random.default_rng(3)
    out = {}
    for terrain in ("brick", "rough_asphalt"):
        rows = []
        for _ in range(6):
            left, right = terrain_profile(terrain, 80.0, 0.02, rng, family_spec(terrain, rng))
            for a, b in segment_bounds(left.size, S):
                rows.append((left[a:b], right[a:b]))
        L, R = np.array([r[0] for r in rows]), np.array([r[1] for r in rows])
        out[terrain] = coherence_batch(L, R, np.full(len(rows), 5.0), S).mean(axis=0)
    above = [k for k, (lo, _hi) in enumerate(coherence_bands(S)) if lo >= S.band_hi]
    assert above and np.all(out["brick"][above] > 0.3) and np.all(np.abs(out["rough_asphalt"][above]) < 0.15)


def test_axle_pairs_are_found_by_the_wheel_suffix():
    assert axle_pairs(["accel_z_fl", "accel_z_fr", "accel_z_rl", "accel_z_rr"]) == [(0, 1), (2, 3)]
    assert axle_pairs(["accel_z_rr", "accel_z_fl", "accel_z_rl"]) == [(2, 0)]
    assert axle_pairs(["accel_z_fl"]) == []


def test_folds_hold_whole_groups_out_and_never_score_augmented_copies():
    from vehest_cli.terrain.classifier import _augmented_splits, _splitter

    y = np.array(["a", "b"] * 30)
    groups = np.repeat(["v1", "v2", "v3"], 20)
    cv, g = _splitter(y, groups, 5)
    splits = list(cv.split(np.zeros((60, 1)), y, g))
    assert len(splits) == 3  # min(folds, groups): three vehicles, three folds
    for tr, te in splits:
        assert len(set(groups[te])) == 1 and not set(groups[tr]) & set(groups[te])
    for tr, te in _augmented_splits(splits, 60, 2):
        assert te.max() < 60  # only originals are scored
        assert not set(tr % 60) & set(te)  # no copy of a scored row is trained on
        assert len(tr) == 3 * len(set(tr % 60))


def test_a_group_column_groups_training_and_a_log_in_two_groups_is_refused(tmp_path):
    from vehest_cli.errors import ConfigError
    from vehest_cli.terrain.labels import group_of, read_labels

    for f in ("a.blf", "b.blf"):
        (tmp_path / f).write_bytes(b"x")
    (tmp_path / "labels.csv").write_text("file,t_start,t_end,label,group\na.blf,0,10,gravel,van\n"
                                         "b.blf,0,5,brick,\n")
    rows = read_labels(tmp_path)
    assert group_of("a.blf", rows["a.blf"]) == "van" and group_of("b.blf", rows["b.blf"]) == "b.blf"
    (tmp_path / "labels.csv").write_text("file,t_start,t_end,label,group\na.blf,0,10,gravel,van\n"
                                         "a.blf,10,20,brick,truck\n")
    with pytest.raises(ConfigError, match="lines 2, 3: a.blf has more than one group"):
        read_labels(tmp_path)


def test_training_by_group_on_one_wheel_says_so_and_a_model_without_coherence_still_loads(tmp_path):
    """One wheel: no axle, so no coherence (said, not silent); two groups of two logs each:
    two folds, each holding a group out.  Its model.json without the coherence key (as models
    before it was added are) loads and classifies."""
    from vehest_cli.config import load_config
    from vehest_cli.terrain.model import load_terrain_model
    from vehest_cli.terrain.training import TrainSettings, train_terrain

    src = REPO / "sample_logs" / "terrain"
    folder = tmp_path / "labelled"
    folder.mkdir()
    for f in src.glob("*.blf"):
        shutil.copy(f, folder / f.name)
    lines = (src / "labels.csv").read_text().splitlines()
    grouped = [lines[0] + ",group"] + [ln + ("," + ("early" if ln.split(",")[0] in ("terrain_00.blf", "terrain_01.blf")
                                                      else "late")) for ln in lines[1:]]
    (folder / "labels.csv").write_text("\n".join(grouped) + "\n")
    report = train_terrain(folder, load_config(DEFAULT_CONFIG), tmp_path / "m",
                           TrainSettings(channels=["accel_z_fl"], exclude=["grass"]))
    assert report["cv_folds"] == 2 and report["cv_grouping"] == "2 groups (labels.csv group column)"
    assert not report["coherence"] and any("no left-right coherence" in n for n in report["notes"])
    meta = json.loads((tmp_path / "m" / "model.json").read_text())
    del meta["features"]["coherence"]
    (tmp_path / "m" / "model.json").write_text(json.dumps(meta))
    model = load_terrain_model(tmp_path / "m")
    assert model.features.coherence is False and model.classifier.n_features == model.features.n_features


def test_a_gain_moves_the_features_as_with_gain_says_and_level_copies_draw_it_per_segment():
    """The same roads measured through a louder chain: features of ``g x`` profile (the
    feature code itself, an independent path) equal ``with_gain`` of the features of the
    profile; coherence unchanged.  ``level_copies``: per-segment gains of the stated sd."""
    from vehest_cli.terrain.features import features_batch, level_copies, with_gain

    rng = np.random.default_rng(5)
    Z, R = _tracks(60, rng), _tracks(60, rng)
    v = rng.uniform(3.0, 30.0, 60)
    g_db = rng.uniform(-6, 6, 60)
    a = 10 ** (g_db / 20)[:, None]
    X = np.column_stack([features_batch(Z, v, S), coherence_batch(Z, R, v, S)])
    Xg = np.column_stack([features_batch(a * Z, v, S), coherence_batch(a * Z, a * R, v, S)])
    np.testing.assert_allclose(with_gain(X, S, g_db), Xg, rtol=1e-9, atol=1e-9)
    copies = level_copies(X, S, 3.0, n=2, seed=0)
    assert len(copies) == 2 and not np.array_equal(copies[0], copies[1])
    nb = bins_for(S)
    shift = (copies[0][:, :nb] - X[:, :nb]) * 10  # dB, the same for every bin of a segment
    assert np.allclose(shift, shift[:, :1]) and 2.0 < shift[:, 0].std() < 4.0
    assert np.array_equal(copies[0][:, nb + 2:], X[:, nb + 2:])  # kurtosis, crest, coherence
    assert level_copies(X, S, 0.0) == [] and level_copies(X, S, 3.0, n=0) == []


def test_the_novelty_gate_is_fitted_on_the_originals_and_the_copies_it_is_told():
    """``train(copies=..., gate_copies=k)``: the SVM trains on every copy, the gate's class means
    are those of the originals and the first k copies only (here a copy far away, which would
    move every mean)."""
    from vehest_cli.terrain.classifier import train

    rng = np.random.default_rng(7)
    centres = rng.normal(0, 3, (3, 6))
    y = np.repeat(np.array(["a", "b", "c"], dtype=object), 40)
    X = centres[np.repeat(np.arange(3), 40)] + rng.normal(0, 0.5, (120, 6))
    far = X + 5.0
    grid = {"svm__estimator__C": [10.0], "svm__estimator__gamma": [0.1]}
    for k, rows in ((0, [X]), (1, [X, far])):
        gated, *_ = train(X, y, np.arange(120) % 4, n_components=4, folds=4, grid=grid, copies=[far], gate_copies=k)
        T = gated.pipeline[:-1].transform(np.vstack(rows))
        yy = np.concatenate([y] * len(rows))
        for (mu, _ci), c in zip(gated.gate_, gated.classes_):
            np.testing.assert_allclose(mu, T[yy == c].mean(axis=0), atol=1e-9)


def test_the_speed_copies_are_the_coherence_of_the_same_spectra_at_the_faster_speed():
    """``trip_segments(coherence_at=...)`` gives each factor the coherence the segment's own
    tracks have at that many times its speed (against ``coherence_batch`` on the same segments),
    and training's copies take those columns instead of the feature-vector approximation."""
    from vehest_cli.terrain.features import segment_bounds, trip_segments
    from vehest_cli.terrain.spatial import SpatialProfile
    from vehest_cli.terrain.training import training_copies

    rng = np.random.default_rng(5)
    s2 = FeatureSettings(segment_m=8.0, band_lo=0.25, band_hi=5.3, coherence=True, coherence_layout=2)
    L, R = (np.concatenate(t) for t in _split_tracks(30, rng, 6.5))
    x = np.arange(L.size) * s2.dx
    speed = np.repeat(rng.uniform(4.0, 30.0, 30), 400)  # one speed per 8 m segment
    at = {1.5: None, 2.5: None}
    X, info = trip_segments(SpatialProfile(x, L, x / 10.0, speed, s2.dx), s2, zs=[L, R], pairs=[(0, 1)],
                            coherence_at=at)
    ok = [i for i, row in enumerate(info) if not row[5]]
    bounds = np.array(segment_bounds(L.size, s2))[ok]
    v = speed[bounds[:, 0]]
    ZL = np.array([L[a:b] for a, b in bounds])
    ZR = np.array([R[a:b] for a, b in bounds])
    first = bins_for(s2) + len(STAT_NAMES)
    assert np.allclose(X[:, first:], coherence_batch(ZL, ZR, v, s2))
    for f in at:
        assert np.allclose(at[f], coherence_batch(ZL, ZR, v * f, s2))
    copies, n_speed = training_copies(X, v, s2, [1.5, 2.5], 0.0, 0, at)
    assert n_speed == 2
    for f, c in zip((1.5, 2.5), copies):
        assert np.array_equal(c[:, :first], X[:, :first]) and np.array_equal(c[:, first:], at[f])
