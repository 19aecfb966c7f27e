"""Terrain classification (Ward and Iagnemma): the inverse quarter car against a forward
simulation written here, the spatial resampling and impulse handling against analytic
profiles, speed invariance of the features on the simulator's roads, labels validation, the
commands end to end and the shipped model on the sample logs."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import signal

from vehest_cli.terrain.features import FeatureSettings, features
from vehest_cli.terrain.impulses import detect, events, remove
from vehest_cli.terrain.quarter_car import QuarterCar, highpass, road_profile
from vehest_cli.terrain.spatial import spatial_profile

from .conftest import DEFAULT_CONFIG, REPO

QC = QuarterCar(325.0, 32.5, 25_000.0, 1_800.0, 200_000.0, 50.0)


def _forward(y: np.ndarray, fs: float, qc: QuarterCar = QC) -> np.ndarray:
    """Unsprung acceleration over road ``y`` from the quarter car's equations of motion, written
    out here as a state space and run by scipy (independent of vehest's transfer function)."""
    ms, mu, ks, bs, kt, bt = qc.sprung_kg, qc.unsprung_kg, qc.spring_npm, qc.damper_nspm, qc.tyre_npm, \
        qc.tyre_damping_nspm
    # states zs, vs, zu, vu; inputs road height and its rate
    A = np.array([[0, 1, 0, 0], [-ks / ms, -bs / ms, ks / ms, bs / ms], [0, 0, 0, 1],
                  [ks / mu, bs / mu, -(ks + kt) / mu, -(bs + bt) / mu]])
    B = np.array([[0, 0], [0, 0], [0, 0], [kt / mu, bt / mu]])
    t = np.arange(y.size) / fs
    _, acc, _ = signal.lsim((A, B, A[3:4], B[3:4]), np.column_stack([y, np.gradient(y, 1 / fs)]), t)
    return acc


def test_inverse_quarter_car_recovers_the_road_from_a_forward_simulation():
    fs = 500.0
    rng = np.random.default_rng(0)
    sos = signal.butter(2, [0.8, 60], "band", fs=fs, output="sos")
    y = signal.sosfiltfilt(sos, rng.standard_normal(int(40 * fs))) * 0.01
    acc = _forward(y, fs) + 9.81  # gravity included, as measured
    prof = road_profile(acc, fs, QC)
    ref = highpass(y, fs)
    mid = slice(int(8 * fs), -int(8 * fs))  # away from the run's ends
    err = np.sqrt(np.mean((prof[mid] - ref[mid]) ** 2)) / np.std(ref[mid])
    assert err < 0.02
    assert np.isnan(prof[:10]).all()  # the edges are dropped, not guessed


def test_spatial_resampling_collapses_stops_and_keeps_the_wavelength():
    fs = 500.0
    t = np.arange(int(60 * fs)) / fs
    speed = np.clip(8 * np.sin(np.pi * t / 60) ** 2 * 2, 0, None)
    speed[int(20 * fs):int(25 * fs)] = 0.0  # a stop
    from vehest_cli.terrain.spatial import distance

    d = distance(t, speed)
    height = 0.01 * np.sin(2 * np.pi * d / 1.25)  # a 1.25 m wavelength road under the wheel
    prof = spatial_profile(t, height, speed, dx=0.02, min_speed_mps=0.5)
    ok = np.isfinite(prof.z)
    assert ok.mean() > 0.9
    np.testing.assert_allclose(prof.z[ok], 0.01 * np.sin(2 * np.pi * prof.x[ok] / 1.25), atol=2e-4)
    # the stop is a point on the distance axis: no grid spacing repeats
    assert np.all(np.diff(prof.x) > 0) and abs(prof.x[-1] - d[-1]) < 0.02


def test_impulses_are_found_reported_and_cut_with_continuity():
    dx = 0.02
    x = np.arange(int(200 / dx)) * dx
    rng = np.random.default_rng(1)
    z = np.cumsum(rng.normal(0, 1e-4, x.size))
    z -= signal.savgol_filter(z, 501, 2)
    pothole = (x > 120) & (x < 120.5)
    z[pothole] -= 0.05
    mask, ratio = detect(z, dx)
    found = events(mask, z, ratio, x, x / 10.0)
    assert len(found) == 1
    # the 1 m window sees it half a metre early, grown by 0.2 m: within 0.7 m of either edge
    assert 119.25 < found[0].x_start_m < 120.0 and 120.5 < found[0].x_end_m < 121.25
    assert found[0].peak_to_peak_m > 0.04
    stitched, keep = remove(z, mask)
    assert stitched.size == keep.size < z.size
    assert np.max(np.abs(np.diff(stitched))) < 5 * np.max(np.abs(np.diff(z[~pothole])))


def test_features_are_speed_invariant_on_the_simulators_road():
    """The same simulated gravel driven at 5 and 25 m/s through the quarter car: the features
    move far less between speeds than between gravel and smooth asphalt."""
    from vehest_cli.sim.road import terrain_profile

    fsets = FeatureSettings(segment_m=8.0, band_lo=0.25, band_hi=5.3)
    feats = {}
    for terrain in ("gravel", "smooth_asphalt"):
        left, _ = terrain_profile(terrain, 400.0, 0.005, np.random.default_rng(2))
        xr = np.arange(left.size) * 0.005
        for v in (5.0, 25.0):
            fs = 500.0
            t = np.arange(int(xr[-1] / v * fs)) / fs
            y = np.interp(t * v, xr, left)
            prof = spatial_profile(t, road_profile(_forward(y, fs), fs, QC), np.full(t.size, v), 0.02, 0.5)
            z = prof.z
            segs = [z[a:a + 400] for a in range(0, z.size - 400, 400) if np.isfinite(z[a:a + 400]).all()]
            feats[terrain, v] = np.mean([features(s, v, fsets) for s in segs], axis=0)
    speed_shift = np.linalg.norm(feats["gravel", 5.0] - feats["gravel", 25.0])
    class_gap = np.linalg.norm(feats["gravel", 5.0] - feats["smooth_asphalt", 5.0])
    assert speed_shift < 0.2 * class_gap


@pytest.mark.parametrize("segment_m", [8.0, 4.0])
def test_the_band_starts_at_the_segments_first_line(segment_m):
    """One wave per segment (the first periodogram line, Ward and Iagnemma's f_min = 1/L) reads
    in the lowest PSD bin at its analytic level: a Hann-windowed sinusoid of amplitude A on a
    line has the one-sided PSD A^2 L / 3 there (its variance A^2 / 2 spread 1/3 : 1/6 : 1/6 over
    the line and its two neighbours), the profile's high-pass divided out."""
    from vehest_cli.terrain.features import _highpass_gain, band_for

    lo, hi = band_for(175.0, 33.0, segment_m)
    assert lo == pytest.approx(1.0 / segment_m)
    s = FeatureSettings(segment_m=segment_m, band_lo=lo, band_hi=hi, n_bins=12)
    x = np.arange(int(round(segment_m / s.dx))) * s.dx
    amplitude, v = 0.01, 20.0
    z = amplitude * np.sin(2 * np.pi * x / segment_m)
    gain = _highpass_gain(np.array([1.0 / segment_m]), np.array([v]), s)[0, 0]
    expected = np.log10(amplitude ** 2 * segment_m / 3 / gain ** 2)
    assert features(z, v, s)[0] == pytest.approx(expected, abs=0.02)


def test_an_accelerometer_too_slow_for_the_band_is_refused(tmp_path, capsys):
    """At 20 Hz the accelerometer resolves 7 Hz (``usable_fraction`` 0.35), 0.21 cycles/m up to
    33 m/s: not even the third line (0.375 cycles/m) of an 8 m segment.  ``train-terrain`` refuses
    it as a config error (exit 2) saying how to fix it, no traceback, no model folder."""
    from .conftest import run_cli

    code, _, err = run_cli(capsys, "train-terrain", REPO / "sample_logs" / "terrain", "-c", DEFAULT_CONFIG,
                           "-o", tmp_path / "m", "--exclude", "grass", "--rate", "20")
    assert code == 2 and "too narrow" in err and "Traceback" not in err and not (tmp_path / "m").exists()


# -- labels --------------------------------------------------------------------------------------

@pytest.mark.parametrize("rows,expect", [
    ("a.blf,0,10,gravel\nb.blf,0,5,brick\n", "line 3: b.blf is not in"),
    ("a.blf,0,10,gravel\na.blf,8,12,brick\n", "lines 2 and 3: a.blf rows overlap"),
    ("a.blf,x,10,gravel\n", "line 2: t_start/t_end 'x'"),
    ("a.blf,5,5,gravel\n", "line 2: t_end 5 is not after t_start 5"),
])
def test_a_bad_labels_file_is_refused_with_the_exact_rows(tmp_path, rows, expect):
    from vehest_cli.errors import ConfigError
    from vehest_cli.terrain.labels import read_labels

    (tmp_path / "a.blf").write_bytes(b"x")
    (tmp_path / "labels.csv").write_text("file,t_start,t_end,label\n" + rows)
    with pytest.raises(ConfigError, match=expect):
        read_labels(tmp_path)


def test_a_class_with_too_few_segments_is_refused_naming_its_rows(tmp_path, capsys):
    import shutil

    from vehest_cli.cli import main

    src = REPO / "sample_logs" / "terrain"
    for f in src.glob("*.blf"):
        shutil.copy(f, tmp_path / f.name)
    lines = (src / "labels.csv").read_text().splitlines()
    lines.append("terrain_03.blf,73.3,74.0,mud")  # 0.7 s of mud: no whole segment
    (tmp_path / "labels.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(SystemExit) as exc:
        main(["train-terrain", str(tmp_path), "-c", str(DEFAULT_CONFIG), "-o", str(tmp_path / "m")])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "mud (0 segments; labels.csv lines" in err and not (tmp_path / "m" / "model.json").exists()


# -- commands and the shipped model ----------------------------------------------------------------

@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    from vehest_cli.config import load_config
    from vehest_cli.terrain.training import TrainSettings, train_terrain

    out = tmp_path_factory.mktemp("terrain") / "model"
    report = train_terrain(REPO / "sample_logs" / "terrain", load_config(DEFAULT_CONFIG), out,
                           TrainSettings(exclude=["grass"], folds=3))
    return out, report


def test_training_reports_a_cross_validated_confusion_and_writes_a_versioned_model(trained):
    from vehest_cli.terrain.model import load_terrain_model

    out, report = trained
    meta = json.loads((out / "model.json").read_text())
    assert meta["schema"] == "vehest.terrain-model/1"
    assert set(meta["classes"]) == {"smooth_asphalt", "rough_asphalt", "gravel", "brick", "dirt_road"}
    assert meta["quarter_car"]["sprung_kg"] == 324.0 and meta["features"]["segment_m"] == 8.0
    assert {"scikit-learn", "numpy"} <= set(meta["libraries"]) and meta["arrays"]["probe"]["outputs"]
    assert not (out / "model.pkl").exists() and (out / "model.npz").is_file()
    cm = np.array(report["cv_confusion"]["counts"])
    assert cm.sum() == report["segments"] and report["cv"]["correct_of_labelled"] > 0.9
    # the cross-validation scored as classify labels (the continuity prior), and each segment alone
    assert meta["change_m"] == 250.0 and report["change_m"] == 250.0
    assert report["cv_each_segment"]["segments"] == report["segments"]
    assert load_terrain_model(out).change_m == 250.0


def test_classify_the_held_out_grass_as_unknown_and_the_rest_by_label(trained, tmp_path, capsys):
    from vehest_cli.cli import main
    from vehest_cli.terrain.labels import label_of, read_labels

    out, _ = trained
    with pytest.raises(SystemExit) as exc:
        main(["classify", str(REPO / "sample_logs" / "terrain" / "terrain_03.blf"), "--model", str(out),
              "-c", str(DEFAULT_CONFIG), "-o", str(tmp_path), "--json"])
    assert exc.value.code == 0
    import csv

    rows = list(csv.DictReader(open(tmp_path / "terrain.csv")))
    assert list(rows[0]) == ["t_start", "t_end", "x_start_m", "x_end_m", "label", "probability", "reason",
                             "segment_label", "segment_probability"]
    labels = read_labels(REPO / "sample_logs" / "terrain")["terrain_03.blf"]
    truth = [(label_of(labels, float(r["t_start"]), float(r["t_end"])), r["label"]) for r in rows]
    grass = [p for t, p in truth if t == "grass"]
    others = [(t, p) for t, p in truth if t not in (None, "grass")]
    assert np.mean([p == "unknown" for p in grass]) >= 0.6
    assert np.mean([t == p for t, p in others]) >= 0.85
    # each segment on its own too (the label before the continuity prior)
    own = [(label_of(labels, float(r["t_start"]), float(r["t_end"])), r["segment_label"]) for r in rows]
    assert np.mean([p == "unknown" for t, p in own if t == "grass"]) >= 0.6
    assert np.mean([t == p for t, p in own if t not in (None, "grass")]) >= 0.85


def test_default_config_ships_a_terrain_model_that_maps_the_ride_sample(tmp_path, capsys):
    from vehest_cli.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["estimate", str(REPO / "sample_logs" / "ride" / "mixed_ride.blf"), "-c", str(DEFAULT_CONFIG),
              "-o", str(tmp_path), "--json"])
    assert exc.value.code == 0
    summ = json.loads(capsys.readouterr().out)
    truth = json.loads((REPO / "sample_logs" / "ride" / "truth.json").read_text())
    total = sum(s["x_end_m"] - s["x_start_m"] for s in truth["terrain_segments"])
    for seg in truth["terrain_segments"]:
        share = (seg["x_end_m"] - seg["x_start_m"]) / total
        assert summ["terrain"]["fractions"].get(seg["label"], 0) == pytest.approx(share, abs=0.08), seg["label"]
    impulses = list(open(tmp_path / "impulses.csv"))[1:]
    x_found = [float(r.split(",")[2]) for r in impulses]
    L = truth["vehicle"]["wheelbase_m"]
    for imp in truth["impulses"][:2]:  # pothole and speed bump: found where the front wheels met them
        # odometer from the wheel speeds: up to 1 % scale error in the simulator
        assert any(abs(x - (imp["x_m"] - L)) < 1.0 + 0.01 * imp["x_m"] for x in x_found), imp["type"]


def test_a_stationary_trip_or_one_without_speed_says_so(tmp_path, capsys):
    from vehest_cli.cli import main
    from vehest_cli.io.tripfile import TripTable, write_trip

    t = np.arange(5000) / 500.0
    cols = {"t": t, **{f"accel_z_{w}": 9.81 + 0.01 * np.random.default_rng(0).standard_normal(t.size)
                       for w in ("fl", "fr", "rl", "rr")}}
    write_trip(TripTable(dict(cols), {"rate_hz": 500.0}), tmp_path / "nospeed.parquet")
    write_trip(TripTable({**cols, "speed": np.zeros(t.size)}, {"rate_hz": 500.0}), tmp_path / "parked.parquet")
    for name, expect in (("nospeed", "speed"), ("parked", "stationary")):
        with pytest.raises(SystemExit) as exc:
            main(["classify", str(tmp_path / f"{name}.parquet"), "--model", str(REPO / "configs" / "terrain-model"),
                  "-o", str(tmp_path / name)])
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert expect in err and "Traceback" not in err


def test_a_model_for_another_quarter_car_is_flagged(tmp_path):
    from vehest_cli.terrain.model import load_terrain_model

    other = QuarterCar(575.0, 82.0, 92_500.0, 6_400.0, 400_000.0, 300.0)
    model = load_terrain_model(REPO / "configs" / "terrain-model", other)
    assert any("quarter car differs" in n for n in model.notes)
    assert not load_terrain_model(REPO / "configs" / "terrain-model",
                                  QuarterCar(324.0, 41.0, 36_750.0, 2_850.0, 220_000.0, 150.0)).notes


def test_an_unusable_model_in_an_optional_step_is_a_warning_not_a_failure(tmp_path, capsys):
    import shutil

    import yaml

    from vehest_cli.cli import main

    shutil.copytree(REPO / "configs" / "terrain-model", tmp_path / "m")
    (tmp_path / "m" / "model.npz").write_bytes(b"not an npz")
    cfg = yaml.safe_load(DEFAULT_CONFIG.read_text())
    cfg["sources"]["dbc"] = [str(REPO / "configs" / "vehest_demo.dbc")]
    cfg["pipeline"] = [{"estimator": "rls", "optional": True},
                       {"terrain": {"model": str(tmp_path / "m")}, "optional": True}]
    cfg["outputs"] = {"report": "none"}  # the page is tested elsewhere
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(cfg))
    with pytest.raises(SystemExit) as exc:
        main(["estimate", str(REPO / "sample_logs" / "ride" / "mixed_ride.blf"), "-c", str(tmp_path / "c.yaml"),
              "-o", str(tmp_path / "o"), "--json"])
    assert exc.value.code == 0
    summ = json.loads(capsys.readouterr().out)
    assert summ["terrain"] is None and summ["estimates"]["rls"]["value_kg"] is not None
    assert any("terrain skipped" in w and "does not match the hash" in w for w in summ["warnings"])
    cfg["pipeline"][1]["optional"] = False  # required: the same model is an error naming the file
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(cfg))
    with pytest.raises(SystemExit) as exc:
        main(["estimate", str(REPO / "sample_logs" / "ride" / "mixed_ride.blf"), "-c", str(tmp_path / "c.yaml"),
              "-o", str(tmp_path / "o2")])
    assert exc.value.code == 2 and "model.npz" in capsys.readouterr().err


def test_training_without_the_continuity_prior_scores_each_segment_alone(tmp_path):
    """change_m 0: the cross-validation's labels are each segment's own, so its two reports agree
    and the model file says 0 (classify then labels each segment alone)."""
    from vehest_cli.config import load_config
    from vehest_cli.terrain.model import load_terrain_model
    from vehest_cli.terrain.training import TrainSettings, train_terrain

    report = train_terrain(REPO / "sample_logs" / "terrain", load_config(DEFAULT_CONFIG), tmp_path / "m",
                           TrainSettings(exclude=["grass"], folds=3, change_m=0.0))
    assert report["cv"] == report["cv_each_segment"]
    assert load_terrain_model(tmp_path / "m").change_m == 0.0


def test_level_augmentation_option_reaches_training_and_a_bad_value_is_refused(tmp_path, capsys, monkeypatch):
    """``train-terrain --level-augment-db``: the value goes into the settings train-terrain trains
    with (0: no level copy, and the gate sees the speed copies only either way); a negative one
    is a usage error (exit 2) naming the option, before any log is read or folder written."""
    from vehest_cli.terrain import training
    from vehest_cli.terrain.features import mask_unresolved
    from vehest_cli.terrain.settings import TrainSettings

    from .conftest import run_cli

    seen = []
    monkeypatch.setattr(training, "train_terrain", lambda folder, cfg, out, ts, *a: seen.append(ts) or {"model": "m"})
    for value in ("0", "4.5"):
        code, _, err = run_cli(capsys, "train-terrain", REPO / "sample_logs" / "terrain", "-c", DEFAULT_CONFIG,
                               "-o", tmp_path / "m", "--level-augment-db", value, "--json")
        assert code == 0, err
    assert [ts.level_augment_db for ts in seen] == [0.0, 4.5]
    code, _, err = run_cli(capsys, "train-terrain", REPO / "sample_logs" / "terrain", "-c", DEFAULT_CONFIG,
                           "-o", tmp_path / "bad", "--level-augment-db", "-1")
    assert code == 2 and "level-augment-db" in err and "Traceback" not in err and not (tmp_path / "bad").exists()

    s = FeatureSettings(segment_m=8.0, band_lo=0.25, band_hi=5.3, coherence=True)
    X = np.random.default_rng(0).normal(size=(20, s.n_features))
    v = np.full(20, 20.0)
    ts = TrainSettings()
    for db, n_expected in ((0.0, len(ts.speed_augment)), (3.0, len(ts.speed_augment) + 1)):
        copies, gate = training.training_copies(X, v, s, ts.speed_augment, db, ts.level_copies)
        assert len(copies) == n_expected and gate == len(ts.speed_augment)
        for c, f in zip(copies, ts.speed_augment):
            np.testing.assert_array_equal(c, mask_unresolved(X, v, s, f))
