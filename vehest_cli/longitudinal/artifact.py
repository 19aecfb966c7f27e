"""Calibrated longitudinal force models as versioned artifacts (a folder).

    MODEL_DIR/model.json    schema vehest.longitudinal-model/1: library versions, the vehicle
                            values it was calibrated for, signal settings, features, the fitted
                            parameters, cross-validation and training statistics
    MODEL_DIR/model.npz     the hybrid model's network as arrays (``predictors.MlpRegressor``;
                            hash and a probe of its predictions in model.json;
                            ``vehest_cli/artifacts.py``): never a pickle

Loading refuses, with the reason, a folder whose schema is unknown, whose vehicle values or
signal settings differ from the config's (the parameters would not mean the same thing), or
whose arrays do not match their hash or do not reproduce the network's stored predictions,
and a pickle folder of an earlier version (with how to convert it).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..artifacts import ArtifactError, check_probe, fingerprint_check, load_arrays, read_meta, save
from ..predictors import ArraysError, MlpRegressor
from .force_model import HYBRID_FEATURES, THETA, ForceModel
from .signals import Powertrain

SCHEMA = "vehest.longitudinal-model/1"
WHAT = "longitudinal model"
RETRAIN = "recalibrate with vehest calibrate-longitudinal"

__all__ = ["ArtifactError", "SCHEMA", "save_model", "load_model"]


def save_model(out_dir: Path, meta: dict, network=None, probe_X: np.ndarray | None = None) -> Path:
    """``network``: the fitted scikit-learn regressor of the hybrid model, stored as arrays;
    the probe records its own predictions, which the arrays must reproduce when loaded."""
    if network is None:
        return save(out_dir, SCHEMA, meta)
    arrays = MlpRegressor.from_sklearn(network).arrays()
    outputs = network.predict(probe_X) if probe_X is not None and len(probe_X) else None
    return save(out_dir, SCHEMA, meta, arrays, probe_X, outputs)


def _theta(d: dict) -> np.ndarray:
    return np.array([float(d[k]) for k in THETA])


def load_model(path: Path, pt: Powertrain, settings: dict, hybrid: bool = True) -> dict[str, ForceModel]:
    """``{"longitudinal": calibrated[, "longitudinal_hybrid": hybrid]}`` from a model folder."""
    mj, meta = read_meta(path, SCHEMA, WHAT)
    fingerprint_check(WHAT, mj, "vehicle values", meta.get("vehicle", {}), pt.fingerprint(),
                      "recalibrate for this vehicle config")
    fingerprint_check(WHAT, mj, "signal settings", meta.get("settings", {}), settings,
                      "use the same lowpass_hz / grade_lowpass_hz / rate_hz or recalibrate")
    cal = meta["calibrated"]
    out = {"longitudinal": ForceModel("calibrated", _theta(cal["theta"]), None, float(cal["model_rel_sd"]), None,
                                      str(path), cal.get("residual_ratio"))}
    hy = meta.get("hybrid")
    if hybrid and hy:
        if list(hy.get("features", [])) != list(HYBRID_FEATURES):
            raise ArtifactError(f"{WHAT}: {mj} uses features {hy.get('features')}, this vehest computes "
                                f"{list(HYBRID_FEATURES)}; recalibrate")
        try:
            network = MlpRegressor(load_arrays(mj, meta, WHAT, RETRAIN))
        except ArraysError as exc:
            raise ArtifactError(f"{WHAT}: {mj.parent / 'model.npz'}: {exc}; {RETRAIN}") from None
        if network.n_features != len(HYBRID_FEATURES):
            raise ArtifactError(f"{WHAT}: {mj}: the network takes {network.n_features} features, this vehest "
                                f"computes {len(HYBRID_FEATURES)}; {RETRAIN}")
        check_probe(network.predict, meta, mj, WHAT, RETRAIN)
        notes = []
        out["longitudinal_hybrid"] = ForceModel("hybrid", _theta(hy["theta"]), None, float(hy["model_rel_sd"]),
                                                network, str(path), hy.get("residual_ratio"), notes)
    return out
