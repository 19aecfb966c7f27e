"""Calibrated longitudinal force models as versioned artifacts (a folder).

    MODEL_DIR/model.json    schema vehest.longitudinal-model/1: library versions, the vehicle
                            values it was calibrated for, signal settings, features, the fitted
                            parameters, cross-validation and training statistics
    MODEL_DIR/model.pkl     the scikit-learn network of the hybrid model (pickle, hash and a
                            probe of its predictions in model.json; ``vehest_cli/artifacts.py``)

Loading refuses, with the reason, a folder whose schema is unknown, whose vehicle values or
signal settings differ from the config's (the parameters would not mean the same thing), or
whose pickle does not match its hash or (written by another scikit-learn version) no longer
reproduces its stored predictions.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..artifacts import ArtifactError, fingerprint_check, load_estimator, read_meta, save
from .force_model import HYBRID_FEATURES, THETA, ForceModel
from .signals import Powertrain

SCHEMA = "vehest.longitudinal-model/1"
WHAT = "longitudinal model"

__all__ = ["ArtifactError", "SCHEMA", "save_model", "load_model"]


def save_model(out_dir: Path, meta: dict, network=None, probe_X: np.ndarray | None = None) -> Path:
    return save(out_dir, SCHEMA, meta, network, probe_X)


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
        network, notes = load_estimator(mj, meta, WHAT)
        out["longitudinal_hybrid"] = ForceModel("hybrid", _theta(hy["theta"]), None, float(hy["model_rel_sd"]),
                                                network, str(path), hy.get("residual_ratio"), notes)
    return out
