"""``vehest convert-model DIR --trust-pickle``: a model folder of vehest 0.1 (a pickle) to
the array form (``artifacts.py``), once, for a folder whose origin the user vouches for.

Unpickling runs whatever code the pickle holds, so this is the one place vehest does it, and
only when asked with ``--trust-pickle``.  The pickle's sha256 in its model.json is checked
first (it guards against damage, not against tampering: whoever can replace the pickle can
replace the hash beside it).  The converted arrays must reproduce the pickled estimator's
outputs on the folder's stored probe and on the probe's rows again through the unpickled
object; then the new model.npz and model.json are written and the pickle removed.
"""

from __future__ import annotations

import hashlib
import json
import pickle
import shutil
import warnings
from pathlib import Path

import numpy as np

from ..artifacts import PICKLE_FILE, ArtifactError, regular_bytes, save
from ..errors import ConfigError

SCHEMAS = {"vehest.terrain-model/1": "terrain", "vehest.longitudinal-model/1": "longitudinal"}


def _unpickle(folder: Path, meta: dict):
    info = meta.get("pickle") or {}
    if info.get("file", PICKLE_FILE) != PICKLE_FILE:
        raise ArtifactError(f"convert-model: {folder / 'model.json'} names the pickle {info.get('file')!r}; "
                            f"only {PICKLE_FILE} inside the folder is read")
    blob = regular_bytes(folder / PICKLE_FILE, 256 << 20, "convert-model")
    if hashlib.sha256(blob).hexdigest() != info.get("sha256"):
        raise ArtifactError(f"convert-model: {folder / PICKLE_FILE} does not match the hash in model.json "
                            "(modified or truncated); retrain instead")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # InconsistentVersionWarning: the probe decides
        try:
            return pickle.loads(blob)  # noqa: S301 - only under --trust-pickle (module docstring)
        except Exception as exc:  # noqa: BLE001 - any failure: the folder cannot be converted here
            raise ArtifactError(f"convert-model: {folder / PICKLE_FILE} cannot be loaded with these libraries "
                                f"({type(exc).__name__}: {exc}); retrain instead") from None


def _probe_X(meta: dict) -> np.ndarray | None:
    probe = (meta.get("pickle") or {}).get("probe")
    return np.asarray(probe["X"], float) if probe else None


def convert_model(folder: Path, trust_pickle: bool, out_dir: Path | None = None) -> dict:
    """Convert ``folder`` (in place, or into ``out_dir``); what was done."""
    folder = Path(folder)
    if not trust_pickle:
        raise ConfigError(f"convert-model: loading {folder / PICKLE_FILE} runs whatever code it holds; pass "
                          "--trust-pickle only for a folder you made or whose origin you trust, else retrain")
    mj = folder / "model.json"
    try:
        meta = json.loads(regular_bytes(mj, 16 << 20, "convert-model"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ArtifactError(f"convert-model: {mj} is not readable JSON ({exc})") from None
    kind = SCHEMAS.get(meta.get("schema")) if isinstance(meta, dict) else None
    if kind is None:
        raise ArtifactError(f"convert-model: {mj} is not a vehest model folder (schema {meta.get('schema')!r})")
    if "pickle" not in meta:
        raise ArtifactError(f"convert-model: {folder} holds no pickle: nothing to convert")
    est = _unpickle(folder, meta)
    X = _probe_X(meta)
    stored = np.asarray(meta["pickle"]["probe"]["outputs"], float) if X is not None else None
    if kind == "terrain":
        from ..predictors import SvmClassifier
        from ..terrain.model import probe_outputs

        arrays_model = SvmClassifier.from_sklearn(est)
        ours = (lambda Z: arrays_model.predict_proba(Z)) if X is not None else None
        theirs_full = probe_outputs(est, X) if X is not None else None
        theirs = est.predict_proba(X) if X is not None else None
    else:
        from ..predictors import MlpRegressor

        arrays_model = MlpRegressor.from_sklearn(est)
        ours = arrays_model.predict
        theirs = theirs_full = est.predict(X) if X is not None else None
    if X is not None:
        got = ours(X)
        for name, want in (("the outputs stored at training", stored), ("the unpickled estimator's", theirs)):
            if want is None or got.shape != want.shape or not np.allclose(got, want, rtol=1e-9, atol=1e-12):
                raise ArtifactError(f"convert-model: the arrays do not reproduce {name} on the probe; retrain instead")
    dest = Path(out_dir) if out_dir is not None else folder
    if dest != folder:
        dest.mkdir(parents=True, exist_ok=True)
        for f in folder.iterdir():  # anything else the folder holds (reports, notes), not the pickle
            if f.is_file() and not f.is_symlink() and f.name not in (PICKLE_FILE, "model.json", "model.npz"):
                shutil.copy2(f, dest / f.name)
    new_meta = {k: v for k, v in meta.items() if k not in ("schema", "libraries", "pickle")}
    new_meta["converted"] = {"from": f"{PICKLE_FILE} (sha256 {meta['pickle'].get('sha256')})",
                             "written_by": meta.get("libraries", {})}
    path = save(dest, meta["schema"], new_meta, arrays_model.arrays(), X, theirs_full)
    return {"model": str(path), "kind": kind, "probe_rows": 0 if X is None else int(X.shape[0]),
            "pickle_removed": dest == folder}
