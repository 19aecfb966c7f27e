"""Versioned model folders shared by the longitudinal and terrain models.

    MODEL_DIR/model.json   schema, library versions, what the model was built for (vehicle
                           values, signal or feature settings), training statistics, the
                           pickle's sha256 and a *probe*: a few training inputs with the
                           outputs the fitted estimator gave for them
    MODEL_DIR/model.pkl    the fitted scikit-learn estimator (pickle)

Loading refuses, with the reason: an unknown schema; a pickle that is missing or does not
match its hash; one that cannot be unpickled; and one that, written by another library
version, no longer reproduces its probe outputs (pickles are not portable across
scikit-learn versions, but often still work: the probe decides, not the version string).
What the model was built for is compared by the caller (``fingerprint`` mismatches).
"""

from __future__ import annotations

import hashlib
import json
import pickle
import warnings
from pathlib import Path

import numpy as np

from . import __version__
from .errors import ConfigError
from .io.tripfile import atomic_write_bytes


class ArtifactError(ConfigError):
    """A model folder that cannot be used with this config or these libraries."""


def library_versions() -> dict:
    import platform

    import scipy
    import sklearn

    return {"vehest": __version__, "python": platform.python_version(), "numpy": np.__version__,
            "scipy": scipy.__version__, "scikit-learn": sklearn.__version__}


def _outputs(estimator, X: np.ndarray) -> np.ndarray:
    fn = getattr(estimator, "predict_proba", None) or estimator.predict
    return np.asarray(fn(X), float)


def save(out_dir: Path, schema: str, meta: dict, estimator=None, probe_X: np.ndarray | None = None) -> Path:
    """Write the folder (each file atomically; model.json last: it marks the folder complete)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    meta = {"schema": schema, "libraries": library_versions(), **meta}
    if estimator is not None:
        blob = pickle.dumps(estimator, protocol=pickle.HIGHEST_PROTOCOL)
        atomic_write_bytes(out_dir / "model.pkl", lambda tmp: Path(tmp).write_bytes(blob))
        meta["pickle"] = {"file": "model.pkl", "sha256": hashlib.sha256(blob).hexdigest()}
        if probe_X is not None and len(probe_X):
            probe_X = np.asarray(probe_X, float)
            meta["pickle"]["probe"] = {"X": probe_X.tolist(), "outputs": _outputs(estimator, probe_X).tolist()}
    path = out_dir / "model.json"
    atomic_write_bytes(path, lambda tmp: Path(tmp).write_text(json.dumps(meta, indent=1)))
    return path


def read_meta(path: Path, schema: str, what: str) -> tuple[Path, dict]:
    path = Path(path)
    mj = path / "model.json" if path.is_dir() or not path.suffix else path
    if not mj.exists():
        raise ArtifactError(f"{what}: {mj} not found")
    try:
        meta = json.loads(mj.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ArtifactError(f"{what}: {mj} is not readable JSON ({exc})") from None
    if meta.get("schema") != schema:
        raise ArtifactError(f"{what}: {mj} has schema {meta.get('schema')!r}, this vehest reads {schema}")
    return mj, meta


def fingerprint_check(what: str, mj: Path, label: str, have: dict, want: dict, fix: str) -> None:
    diff = [f"{k}: model {have.get(k)!r}, config {v!r}" for k, v in want.items() if have.get(k) != v]
    if diff:
        raise ArtifactError(f"{what}: {mj} was built for other {label} ({'; '.join(diff)}); {fix}")


def load_estimator(mj: Path, meta: dict, what: str) -> tuple[object, list[str]]:
    """The unpickled estimator and notes (e.g. another library version that still reproduces
    its probe)."""
    import sklearn

    info = meta.get("pickle") or {}
    pk = mj.parent / info.get("file", "model.pkl")
    try:
        blob = pk.read_bytes()
    except OSError as exc:
        raise ArtifactError(f"{what}: cannot read {pk} ({exc})") from None
    if hashlib.sha256(blob).hexdigest() != info.get("sha256"):
        raise ArtifactError(f"{what}: {pk} does not match the hash in {mj} (modified or truncated); retrain")
    written = meta.get("libraries", {}).get("scikit-learn", "?")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # InconsistentVersionWarning: the probe below decides
        try:
            est = pickle.loads(blob)  # noqa: S301 - our own artifact, hash-checked above
        except Exception as exc:  # noqa: BLE001 - any unpickling failure means: retrain
            raise ArtifactError(f"{what}: {pk} cannot be loaded with scikit-learn {sklearn.__version__} "
                                f"(written by {written}: {exc}); retrain") from None
    notes = []
    probe = info.get("probe")
    if probe:
        got = _outputs(est, np.asarray(probe["X"], float))
        want = np.asarray(probe["outputs"], float)
        if got.shape != want.shape or not np.allclose(got, want, rtol=1e-6, atol=1e-9):
            raise ArtifactError(f"{what}: {pk} (written by scikit-learn {written}, this is {sklearn.__version__}) "
                                "does not reproduce its stored predictions; retrain")
        if written != sklearn.__version__:
            notes.append(f"model written by scikit-learn {written}; reproduces its stored predictions with "
                         f"{sklearn.__version__}")
    return est, notes
