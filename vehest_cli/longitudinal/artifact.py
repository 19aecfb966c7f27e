"""Calibrated longitudinal force models as versioned artifacts (a folder).

    MODEL_DIR/model.json    schema vehest.longitudinal-model/1: library versions, the vehicle
                            values it was calibrated for, signal settings, features, the fitted
                            parameters, cross-validation and training statistics
    MODEL_DIR/hybrid.pkl    the scikit-learn network of the hybrid model (pickle; its sha256 is
                            in model.json)

Loading refuses, with the reason, a folder whose schema is unknown, whose vehicle values or
signal settings differ from the config's (the parameters would not mean the same thing), or
whose pickle was written by another scikit-learn version (pickles are not portable across
versions) or does not match its recorded hash.
"""

from __future__ import annotations

import hashlib
import json
import pickle
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from .force_model import HYBRID_FEATURES, THETA, ForceModel
from .signals import Powertrain

SCHEMA = "vehest.longitudinal-model/1"


class ArtifactError(ConfigError):
    """A model folder that cannot be used with this config or these libraries."""


def library_versions() -> dict:
    import platform

    import scipy
    import sklearn

    from .. import __version__

    return {"vehest": __version__, "python": platform.python_version(), "numpy": np.__version__,
            "scipy": scipy.__version__, "scikit-learn": sklearn.__version__}


def _minor(v: str) -> str:
    return ".".join(v.split(".")[:2])


def save_model(out_dir: Path, meta: dict, network=None) -> Path:
    """Write the folder atomically file by file (model.json last: it is what marks it complete)."""
    from ..io.tripfile import atomic_write_bytes

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    meta = {"schema": SCHEMA, "libraries": library_versions(), **meta}
    if network is not None:
        blob = pickle.dumps(network, protocol=pickle.HIGHEST_PROTOCOL)
        atomic_write_bytes(out_dir / "hybrid.pkl", lambda tmp: Path(tmp).write_bytes(blob))
        meta["hybrid"]["file"] = "hybrid.pkl"
        meta["hybrid"]["sha256"] = hashlib.sha256(blob).hexdigest()
    path = out_dir / "model.json"
    atomic_write_bytes(path, lambda tmp: Path(tmp).write_text(json.dumps(meta, indent=2)))
    return path


def _theta(d: dict) -> np.ndarray:
    return np.array([float(d[k]) for k in THETA])


def load_model(path: Path, pt: Powertrain, settings: dict, hybrid: bool = True) -> dict[str, ForceModel]:
    """``{"longitudinal": calibrated[, "longitudinal_hybrid": hybrid]}`` from a model folder."""
    path = Path(path)
    mj = path / "model.json" if path.is_dir() else path
    if not mj.exists():
        raise ArtifactError(f"longitudinal model: {mj} not found (write one with `vehest calibrate-longitudinal`)")
    try:
        meta = json.loads(mj.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ArtifactError(f"longitudinal model: {mj} is not readable JSON ({exc})") from None
    if meta.get("schema") != SCHEMA:
        raise ArtifactError(f"longitudinal model: {mj} has schema {meta.get('schema')!r}, this vehest reads {SCHEMA}")
    want = pt.fingerprint()
    have = meta.get("vehicle", {})
    diff = [f"{k}: model {have.get(k)!r}, config {v!r}" for k, v in want.items() if have.get(k) != v]
    if diff:
        raise ArtifactError(f"longitudinal model: {mj} was calibrated for another vehicle ({'; '.join(diff)}); "
                            "recalibrate for this vehicle config")
    s_have = meta.get("settings", {})
    sdiff = [f"{k}: model {s_have.get(k)!r}, step {v!r}" for k, v in settings.items() if s_have.get(k) != v]
    if sdiff:
        raise ArtifactError(f"longitudinal model: {mj} was calibrated with other signal settings ({'; '.join(sdiff)}); "
                            "use the same lowpass_hz / grade_lowpass_hz / rate_hz or recalibrate")
    cal = meta["calibrated"]
    out = {"longitudinal": ForceModel("calibrated", _theta(cal["theta"]), None, float(cal["model_rel_sd"]), None,
                                      str(path), cal.get("residual_ratio"))}
    hy = meta.get("hybrid")
    if hybrid and hy:
        libs = meta.get("libraries", {})
        import sklearn

        if _minor(libs.get("scikit-learn", "?")) != _minor(sklearn.__version__):
            raise ArtifactError(f"longitudinal model: {path}/hybrid.pkl was written by scikit-learn "
                                f"{libs.get('scikit-learn')}, this is {sklearn.__version__}; recalibrate (or set "
                                "hybrid: false to use the calibrated physical model only)")
        pk = path / hy.get("file", "hybrid.pkl")
        try:
            blob = pk.read_bytes()
        except OSError as exc:
            raise ArtifactError(f"longitudinal model: cannot read {pk} ({exc})") from None
        if hashlib.sha256(blob).hexdigest() != hy.get("sha256"):
            raise ArtifactError(f"longitudinal model: {pk} does not match the hash in {mj} (modified or truncated)")
        if list(hy.get("features", [])) != list(HYBRID_FEATURES):
            raise ArtifactError(f"longitudinal model: {pk} uses features {hy.get('features')}, this vehest computes "
                                f"{list(HYBRID_FEATURES)}; recalibrate")
        network = pickle.loads(blob)  # noqa: S301 - our own artifact, hash-checked above
        out["longitudinal_hybrid"] = ForceModel("hybrid", _theta(hy["theta"]), None, float(hy["model_rel_sd"]),
                                                network, str(path), hy.get("residual_ratio"))
    return out
