"""Model folders that cannot run code (issue 14): the fitted models are stored as arrays
(``model.npz``, read with ``allow_pickle=False`` after each member's header is checked) and
predicted with numpy; the arrays reproduce the fitted scikit-learn objects (the reference);
pickle folders of vehest 0.1 are refused without being unpickled, and converted only by
``vehest convert-model --trust-pickle``."""

from __future__ import annotations

import hashlib
import io
import json
import pickle
import shutil
import zipfile

import numpy as np
import pytest

from vehest_cli.artifacts import ArtifactError
from vehest_cli.predictors import ArraysError, MlpRegressor, SvmClassifier
from vehest_cli.terrain.classifier import GatedClassifier, make_pipeline
from vehest_cli.terrain.model import load_terrain_model

from .conftest import REPO

SHIPPED = REPO / "configs" / "terrain-model"


def _gated(n_classes: int, n_features: int, seed: int = 0, classes=None):
    rng = np.random.default_rng(seed)
    classes = classes or [f"c{i}" for i in range(n_classes)]
    X = np.vstack([rng.normal(0.7 * i, 1.0, (50, n_features)) for i in range(n_classes)])
    y = np.repeat(classes, 50)
    pipe = make_pipeline(6, n_features).set_params(svm__estimator__C=10.0, svm__estimator__gamma=0.1).fit(X, y)
    return GatedClassifier(pipe).fit_gate(X, y), X


@pytest.mark.parametrize("n_classes", [2, 3, 5])
def test_the_svm_arrays_predict_what_the_fitted_pipeline_predicts(n_classes):
    gated, X = _gated(n_classes, 12, seed=n_classes)
    arr = SvmClassifier.from_sklearn(gated)
    Xt = np.vstack([X[::7], np.random.default_rng(1).normal(1.0, 3.0, (100, 12))])  # inside and far outside
    np.testing.assert_allclose(arr.predict_proba(Xt), gated.predict_proba(Xt), rtol=0, atol=1e-12)
    np.testing.assert_allclose(arr.novelty(Xt), gated.novelty(Xt), rtol=1e-12)
    assert list(arr.classes_) == list(gated.classes_)
    rebuilt = SvmClassifier(list(arr.classes_), arr.arrays())  # through the arrays alone
    np.testing.assert_array_equal(rebuilt.predict_proba(Xt), arr.predict_proba(Xt))


def test_the_network_arrays_predict_what_the_fitted_network_predicts():
    from vehest_cli.longitudinal.calibrate import fit_network

    rng = np.random.default_rng(3)
    X = rng.normal(size=(600, 4)) * [1.0, 50.0, 0.01, 3.0] + [0, 200, 0, -1]
    r = np.sin(X[:, 0]) * 100 + X[:, 1] * 0.3 + rng.normal(0, 5, 600)
    net = fit_network(X, r, (10, 5, 2))
    arr = MlpRegressor(MlpRegressor.from_sklearn(net).arrays())
    Xt = rng.normal(size=(200, 4)) * [2.0, 80.0, 0.02, 5.0]
    np.testing.assert_allclose(arr.predict(Xt), net.predict(Xt), rtol=1e-12, atol=1e-9)


def test_the_shipped_model_holds_no_pickle_and_loads_without_unpickling(monkeypatch):
    def refuse(*_a, **_k):
        raise AssertionError("a model folder was unpickled")

    for name in ("load", "loads", "Unpickler"):
        monkeypatch.setattr(pickle, name, refuse)
    monkeypatch.setattr(np, "load", lambda *a, **k: refuse() if k.get("allow_pickle") else np.lib.npyio.load(*a, **k))
    assert not list(SHIPPED.glob("*.pkl"))
    model = load_terrain_model(SHIPPED)
    assert isinstance(model.classifier, SvmClassifier)


def _pickle_folder(tmp_path, payload=None):
    """A model folder as vehest 0.1 wrote it: model.pkl (``payload`` or a real classifier)
    with its hash and probe in model.json."""
    meta = json.loads((SHIPPED / "model.json").read_text())
    meta.pop("arrays")
    from vehest_cli.terrain.features import FeatureSettings

    n_features = FeatureSettings(**meta["features"]).n_features
    gated, X = _gated(len(meta["classes"]), n_features, classes=meta["classes"])
    blob = pickle.dumps(payload if payload is not None else gated)
    probe = X[::25]
    meta["pickle"] = {"file": "model.pkl", "sha256": hashlib.sha256(blob).hexdigest(),
                      "probe": {"X": probe.tolist(), "outputs": gated.predict_proba(probe).tolist()}}
    d = tmp_path / "old"
    d.mkdir()
    (d / "model.pkl").write_bytes(blob)
    (d / "model.json").write_text(json.dumps(meta))
    return d, gated, probe


class _Evil:
    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return exec, (f"open({self.marker!r}, 'w').write('ran')",)


def test_a_pickle_folder_is_refused_without_running_it(tmp_path, capsys):
    from vehest_cli.cli import main

    marker = tmp_path / "ran"
    d, _, _ = _pickle_folder(tmp_path, _Evil(marker))
    with pytest.raises(ArtifactError, match="convert-model .* --trust-pickle"):
        load_terrain_model(d)
    with pytest.raises(SystemExit) as exc:
        main(["classify", str(REPO / "sample_logs" / "terrain" / "terrain_03.blf"), "--model", str(d),
              "-o", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "pickle" in err and "Traceback" not in err
    assert not marker.exists()


def test_convert_model_needs_trust_then_converts_to_arrays_that_reproduce_the_pickle(tmp_path, capsys):
    from vehest_cli.cli import main

    d, gated, probe = _pickle_folder(tmp_path)
    before = {p.name: p.read_bytes() for p in d.iterdir()}
    with pytest.raises(SystemExit) as exc:
        main(["convert-model", str(d)])
    assert exc.value.code == 2 and "--trust-pickle" in capsys.readouterr().err
    assert {p.name: p.read_bytes() for p in d.iterdir()} == before  # nothing touched
    with pytest.raises(SystemExit) as exc:
        main(["convert-model", str(d), "--trust-pickle", "-o", str(tmp_path / "new")])
    assert exc.value.code == 0
    assert (d / "model.pkl").exists() and not (tmp_path / "new" / "model.pkl").exists()
    model = load_terrain_model(tmp_path / "new")
    np.testing.assert_allclose(model.classifier.predict_proba(probe), gated.predict_proba(probe), atol=1e-12)
    with pytest.raises(SystemExit) as exc:
        main(["convert-model", str(d), "--trust-pickle"])  # in place: the pickle goes
    assert exc.value.code == 0 and not (d / "model.pkl").exists()
    assert "model.pkl removed" in capsys.readouterr().out
    load_terrain_model(d)


def _copy(tmp_path):
    d = tmp_path / "m"
    shutil.copytree(SHIPPED, d)
    return d


def _rewrite(d, members: dict[str, bytes], compress=zipfile.ZIP_STORED):
    """Replace model.npz by these raw members and fix the hash, as an attacker would."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=compress) as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    (d / "model.npz").write_bytes(buf.getvalue())
    meta = json.loads((d / "model.json").read_text())
    meta["arrays"]["sha256"] = hashlib.sha256(buf.getvalue()).hexdigest()
    (d / "model.json").write_text(json.dumps(meta))


def _members(d) -> dict[str, bytes]:
    with zipfile.ZipFile(d / "model.npz") as zf:
        return {n: zf.read(n) for n in zf.namelist()}


def _npy(arr, **kw) -> bytes:
    buf = io.BytesIO()
    np.save(buf, arr, **kw)
    return buf.getvalue()


def test_hostile_arrays_files_are_refused_with_the_reason(tmp_path):
    cases = []
    d = _copy(tmp_path)
    m = _members(d)
    _rewrite(d, m, zipfile.ZIP_DEFLATED)
    cases.append((d, "compressed"))
    d = _copy(tmp_path / "o")
    _rewrite(d, {**_members(d), "gamma.npy": _npy(np.array([{"x": 1}], dtype=object), allow_pickle=True)})
    cases.append((d, "not numbers"))
    d = _copy(tmp_path / "h")
    sv = _members(d)["support_vectors.npy"]
    big = sv.replace(sv[sv.index(b"(") : sv.index(b")") + 1], b"(1000000000000, 10)".ljust(sv.index(b")") + 1 - sv.index(b"(")))
    _rewrite(d, {**_members(d), "support_vectors.npy": big})
    cases.append((d, "does not match its"))
    d = _copy(tmp_path / "s")
    _rewrite(d, {**_members(d), "n_support.npy": _npy(np.array([1.0, 2.0, 3.0, 4.0, 5.0]))})
    cases.append((d, "n_support"))
    d = _copy(tmp_path / "p")
    _rewrite(d, {**_members(d), "../evil.npy": _npy(np.zeros(3))})
    cases.append((d, "not an array name"))
    d = _copy(tmp_path / "e")  # consistent, hash fixed, but not the trained numbers
    a = dict(_members(d))
    a["intercept.npy"] = _npy(np.load(io.BytesIO(a["intercept.npy"])) + 0.5)
    _rewrite(d, a)
    cases.append((d, "do not reproduce"))
    d = _copy(tmp_path / "t")
    (d / "model.npz").write_bytes((d / "model.npz").read_bytes()[:-100])
    cases.append((d, "does not match the hash"))
    d = _copy(tmp_path / "l")
    (d / "model.npz").unlink()
    (d / "model.npz").symlink_to(SHIPPED / "model.npz")
    cases.append((d, "not a regular file"))
    for d, why in cases:
        with pytest.raises(ArtifactError, match=why):
            load_terrain_model(d)


def test_a_model_over_the_size_limit_is_refused_before_it_is_read(tmp_path, monkeypatch):
    from vehest_cli import artifacts

    monkeypatch.setattr(artifacts, "MODEL_BYTES_LIMIT", 1000)
    with pytest.raises(ArtifactError, match="larger than 0 MB"):
        load_terrain_model(_copy(tmp_path))


def test_arrays_of_the_wrong_shape_are_refused_naming_the_array():
    gated, _ = _gated(3, 8)
    arrays = SvmClassifier.from_sklearn(gated).arrays()
    arrays["gate_precision"] = arrays["gate_precision"][:, :3]
    with pytest.raises(ArraysError, match="gate_precision"):
        SvmClassifier(["a", "b", "c"], arrays)
    with pytest.raises(ArraysError, match="W1"):
        MlpRegressor({"x_mean": np.zeros(2), "x_scale": np.ones(2), "y_mean": np.zeros(1), "y_scale": np.ones(1),
                      "n_layers": np.array([2.0]), "W0": np.ones((2, 3)), "b0": np.zeros(3), "W1": np.ones((4, 1)),
                      "b1": np.zeros(1)})
