"""A terrain model.json that is not what train-terrain writes (issue 13) is refused with a
message naming the key, before anything in the folder is loaded."""

from __future__ import annotations

import json
import shutil

import pytest

from vehest_cli.artifacts import ArtifactError
from vehest_cli.terrain.model import load_terrain_model

from .conftest import REPO

MODEL = REPO / "configs" / "terrain-model"


def _variant(tmp_path, change):
    d = tmp_path / "m"
    shutil.copytree(MODEL, d)
    meta = json.loads((d / "model.json").read_text())
    change(meta)
    (d / "model.json").write_text(json.dumps(meta))
    return d


def test_the_shipped_model_loads():
    assert load_terrain_model(MODEL).classes


@pytest.mark.parametrize("change, key", [
    (lambda m: m.pop("features"), "features"),
    (lambda m: m["features"].update(extra_key=1), "extra_key"),
    (lambda m: m["quarter_car"].update(spring_npm="36750"), "quarter_car.spring_npm"),
    (lambda m: m.update(rate_hz=0), "rate_hz"),
    (lambda m: m.update(rate_hz=1e12), "rate_hz"),
    (lambda m: m.update(threshold="high"), "threshold"),
    (lambda m: m.update(change_m=-5.0), "change_m"),
    (lambda m: m.update(change_m=float("inf")), "change_m"),
    (lambda m: m.update(classes=[]), "classes"),
    (lambda m: m["features"].update(n_bins=10**9), "features.n_bins"),
    (lambda m: m["features"].update(coherence_layout=3), "features.coherence_layout"),
    (lambda m: m["features"].update(coherence_layout=1.5), "features.coherence_layout"),
    (lambda m: m.update(channels="accel_z_fl"), "channels"),
])
def test_a_wrong_model_json_is_refused_naming_the_key(tmp_path, change, key):
    with pytest.raises(ArtifactError, match=key.replace(".", r"\.")):
        load_terrain_model(_variant(tmp_path, change))


def test_a_quarter_car_with_a_zero_mass_is_refused(tmp_path):
    with pytest.raises(ArtifactError, match="quarter_car.unsprung_kg"):
        load_terrain_model(_variant(tmp_path, lambda m: m["quarter_car"].update(unsprung_kg=0.0)))


def test_a_model_json_without_the_coherence_layout_is_read_as_layout_1(tmp_path):
    """Models written before layout 2 have no ``coherence_layout``: they are read as layout 1
    (five bands), so the shipped layout-2 model's 24-feature classifier with the key taken out
    no longer matches its settings, and says so."""
    from vehest_cli.terrain.features import FeatureSettings

    meta = json.loads((MODEL / "model.json").read_text())
    assert meta["features"]["coherence_layout"] == 2
    stripped = {k: v for k, v in meta["features"].items() if k != "coherence_layout"}
    assert FeatureSettings(**stripped).n_features == FeatureSettings(**meta["features"]).n_features - 3
    with pytest.raises(ArtifactError, match="the classifier takes 24 features, the feature settings give 21"):
        load_terrain_model(_variant(tmp_path, lambda m: m["features"].pop("coherence_layout")))
