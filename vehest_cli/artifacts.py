"""Versioned model folders shared by the longitudinal and terrain models.

    MODEL_DIR/model.json   schema, library versions, what the model was built for (vehicle
                           values, signal or feature settings), training statistics, the
                           arrays file's sha256 and a *probe*: a few training inputs with the
                           outputs the fitted scikit-learn estimator gave for them
    MODEL_DIR/model.npz    the fitted model as plain float arrays (``predictors.py``): numpy
                           ``.npy`` members, stored uncompressed

Nothing in a model folder can run code: the arrays are read with ``allow_pickle=False``
after every member's header is checked (numbers only, and a shape the member's bytes
actually hold, so a hostile header cannot ask for terabytes), and the predictions are
numpy arithmetic on them.  The folders of earlier versions held a pickle (which runs code
when it is loaded); they are refused with how to retrain or, for a folder whose origin is
trusted, convert (``vehest convert-model DIR --trust-pickle``, ``jobs/convert.py``).

Loading refuses, with the reason: an unknown schema; a pickle folder; an arrays file that is
missing, not a regular file, larger than ``MODEL_BYTES_LIMIT``, not matching its hash
(truncated, damaged), or malformed; and arrays that do not reproduce their probe outputs.
What the model was built for is compared by the caller (``fingerprint`` mismatches).
"""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
from pathlib import Path

import numpy as np

from . import __version__
from .errors import ConfigError
from .io.tripfile import atomic_write_bytes
from .smallfiles import read_regular

ARRAYS_FILE = "model.npz"
PICKLE_FILE = "model.pkl"
MODEL_BYTES_LIMIT = 256 << 20  # an SVM of 100k support vectors x 10 components is 8 MB
MODEL_JSON_LIMIT = 16 << 20
NUMBER_KINDS = "fiub"  # float, signed and unsigned int, bool: never object or structured


class ArtifactError(ConfigError):
    """A model folder that cannot be used with this config or these libraries."""


def library_versions() -> dict:
    import platform

    import scipy
    import sklearn

    return {"vehest": __version__, "python": platform.python_version(), "numpy": np.__version__,
            "scipy": scipy.__version__, "scikit-learn": sklearn.__version__}


def _npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **{k: np.asarray(v, np.float64) for k, v in arrays.items()})  # stored, not deflated
    return buf.getvalue()


def save(out_dir: Path, schema: str, meta: dict, arrays: dict[str, np.ndarray] | None = None,
         probe_X: np.ndarray | None = None, probe_outputs: np.ndarray | None = None) -> Path:
    """Write the folder (each file atomically; model.json last: it marks the folder complete).
    ``probe_outputs``: what the fitted scikit-learn estimator gave for ``probe_X``.  A pickle
    left by an earlier version in the folder is removed once the new files are in place."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    meta = {"schema": schema, "libraries": library_versions(), **meta}
    if arrays is not None:
        blob = _npz_bytes(arrays)
        atomic_write_bytes(out_dir / ARRAYS_FILE, lambda tmp: Path(tmp).write_bytes(blob))
        meta["arrays"] = {"file": ARRAYS_FILE, "sha256": hashlib.sha256(blob).hexdigest()}
        if probe_X is not None and len(probe_X):
            meta["arrays"]["probe"] = {"X": np.asarray(probe_X, float).tolist(),
                                       "outputs": np.asarray(probe_outputs, float).tolist()}
    meta.pop("pickle", None)
    path = out_dir / "model.json"
    atomic_write_bytes(path, lambda tmp: Path(tmp).write_text(json.dumps(meta, indent=1)))
    old = out_dir / PICKLE_FILE
    if old.is_file() and not old.is_symlink():
        old.unlink()
    return path


def regular_bytes(path: Path, limit: int, what: str) -> bytes:
    """The bytes of ``path``, refusing a link, a special file or one over ``limit``."""
    return read_regular(path, limit, ArtifactError, what, follow_links=False)


def read_meta(path: Path, schema: str, what: str) -> tuple[Path, dict]:
    path = Path(path)
    mj = path / "model.json" if path.is_dir() or not path.suffix else path
    if not mj.exists():
        raise ArtifactError(f"{what}: {mj} not found")
    try:
        meta = json.loads(regular_bytes(mj, MODEL_JSON_LIMIT, what))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ArtifactError(f"{what}: {mj} is not readable JSON ({exc})") from None
    if not isinstance(meta, dict):
        raise ArtifactError(f"{what}: {mj} is not a JSON object")
    if meta.get("schema") != schema:
        raise ArtifactError(f"{what}: {mj} has schema {meta.get('schema')!r}, this vehest reads {schema}")
    return mj, meta


def fingerprint_check(what: str, mj: Path, label: str, have: dict, want: dict, fix: str) -> None:
    diff = [f"{k}: model {have.get(k)!r}, config {v!r}" for k, v in want.items() if have.get(k) != v]
    if diff:
        raise ArtifactError(f"{what}: {mj} was built for other {label} ({'; '.join(diff)}); {fix}")


def pickle_folder_message(what: str, folder: Path, retrain: str) -> str:
    return (f"{what}: {folder} holds a pickled model ({PICKLE_FILE}, written by vehest 0.1): a pickle "
            f"can run any code when it is loaded, so vehest no longer loads one. Retrain ({retrain}), or, only "
            f"if you trust where this folder came from, convert it once: vehest convert-model {folder} --trust-pickle")


def parse_npz(blob: bytes, where: str) -> dict[str, np.ndarray]:
    """The arrays of an ``.npz``, checked before numpy reads them: members stored (not
    deflated, so none can inflate), named ``<name>.npy`` without folders, numbers only, and
    each header's shape exactly what the member's bytes hold.  ``ValueError`` naming the
    member otherwise."""
    try:
        zf = zipfile.ZipFile(io.BytesIO(blob))
        infos = zf.infolist()
    except (zipfile.BadZipFile, OSError, ValueError) as exc:
        raise ValueError(f"{where}: not an npz archive ({exc})") from None
    if len(infos) > 4096:
        raise ValueError(f"{where}: {len(infos)} members; a model has a few dozen")
    out = {}
    for info in infos:
        name = info.filename
        if info.compress_type != zipfile.ZIP_STORED:
            raise ValueError(f"{where}: member {name!r} is compressed; vehest writes them stored")
        key = name[:-4] if name.endswith(".npy") else ""
        if not key or "/" in name or "\\" in name or not key.replace("_", "").isalnum():
            raise ValueError(f"{where}: member {name!r} is not an array name")
        try:
            data = zf.read(info)  # stored: at most the archive's own size
            f = io.BytesIO(data)
            version = np.lib.format.read_magic(f)
            read_header = {(1, 0): np.lib.format.read_array_header_1_0,
                           (2, 0): np.lib.format.read_array_header_2_0}.get(version)
            if read_header is None:
                raise ValueError(f"npy format version {version}; vehest writes 1.0")
            shape, _fortran, dtype = read_header(f, max_header_size=10_000)
        except (ValueError, zipfile.BadZipFile, OSError, EOFError, KeyError) as exc:
            raise ValueError(f"{where}: member {name!r}: {exc}") from None
        if dtype.kind not in NUMBER_KINDS or dtype.fields is not None or dtype.hasobject:
            raise ValueError(f"{where}: member {name!r} holds {dtype}, not numbers")
        count = int(np.prod(shape, dtype=object)) if shape else 1
        if len(shape) > 4 or count * dtype.itemsize != len(data) - f.tell():
            raise ValueError(f"{where}: member {name!r}: its header's shape {shape} does not match its "
                             f"{len(data) - f.tell()} bytes")
        f.seek(0)
        try:
            out[key] = np.lib.format.read_array(f, allow_pickle=False)
        except ValueError as exc:
            raise ValueError(f"{where}: member {name!r}: {exc}") from None
    return out


def load_arrays(mj: Path, meta: dict, what: str, retrain: str) -> dict[str, np.ndarray]:
    """The folder's arrays, refusing a pickle folder and anything damaged (module docstring)."""
    folder = mj.parent
    info = meta.get("arrays")
    if "pickle" in meta or (not info and (folder / PICKLE_FILE).exists()):
        raise ArtifactError(pickle_folder_message(what, folder, retrain))
    if not isinstance(info, dict) or info.get("file") != ARRAYS_FILE or not isinstance(info.get("sha256"), str):
        raise ArtifactError(f"{what}: {mj} names no {ARRAYS_FILE} (\"arrays\": {{\"file\": \"{ARRAYS_FILE}\", "
                            f"\"sha256\": ...}}); {retrain}")
    path = folder / ARRAYS_FILE
    blob = regular_bytes(path, MODEL_BYTES_LIMIT, what)
    if hashlib.sha256(blob).hexdigest() != info["sha256"]:
        raise ArtifactError(f"{what}: {path} does not match the hash in {mj} (modified or truncated); {retrain}")
    try:
        return parse_npz(blob, str(path))
    except ValueError as exc:
        raise ArtifactError(f"{what}: {exc}; {retrain}") from None


def check_probe(outputs_of, meta: dict, mj: Path, what: str, retrain: str) -> None:
    """The rebuilt model reproduces the outputs the fitted estimator gave for the probe."""
    probe = (meta.get("arrays") or {}).get("probe")
    if not probe:
        return
    try:
        X = np.asarray(probe["X"], float)
        want = np.asarray(probe["outputs"], float)
        got = np.asarray(outputs_of(X), float)
    except (KeyError, TypeError, ValueError) as exc:
        raise ArtifactError(f"{what}: {mj}: the probe cannot be evaluated ({exc}); {retrain}") from None
    if got.shape != want.shape or not np.allclose(got, want, rtol=1e-9, atol=1e-12):
        raise ArtifactError(f"{what}: {mj}: the arrays do not reproduce the stored predictions (damaged or edited); "
                            f"{retrain}")
