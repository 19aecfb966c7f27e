"""The batch manifest: what has been done, keyed by trip, with the content hash of its log and
the hash of the config it was done with.

``OUT/manifest.json`` is rewritten atomically after every finished trip (the main process
only: workers return results, they never touch it), so a kill at any moment leaves either the
old or the new manifest.  A trip is skipped on a rerun when its log hash, config hash and
status are unchanged and every output file it wrote is still there at its size; failed trips
are retried.  The hash
of a local log is cached against its size and modification time, so an unchanged fleet
folder is not re-read.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from .. import __version__
from ..io.sources import sha256_of
from ..io.tripfile import atomic_write_bytes
from ..pipeline import parse_pipeline

SCHEMA = "vehest.batch-manifest/1"


def config_hash(cfg) -> str:
    """Hash of everything a config makes a result depend on: its validated content, the DBC
    files and the model folders' manifests it names."""
    h = hashlib.sha256(cfg.model_dump_json().encode())
    for p in cfg.sources.dbc:
        h.update(Path(p).read_bytes())
    for folder in model_folders(cfg):
        mj = folder / "model.json"
        if mj.exists():
            h.update(mj.read_bytes())

    h.update(__version__.encode())
    return h.hexdigest()


def model_folders(cfg) -> list[Path]:
    """The model folders the config's pipeline loads (paths resolved when it was parsed)."""
    if cfg.pipeline is None:
        return []
    out = []
    for ps in parse_pipeline(cfg):
        model = getattr(ps.options, "model", None)
        if model and model != "physical":
            out.append(Path(model))
    return out


class Manifest:
    def __init__(self, out_dir: Path):
        self.path = Path(out_dir) / "manifest.json"
        self.trips: dict[str, dict] = {}
        if self.path.exists():
            try:
                data = json.loads(self.path.read_text())
                if data.get("schema") == SCHEMA:
                    self.trips = data.get("trips", {})
            except json.JSONDecodeError:
                self.trips = {}  # never half-written (atomic); unreadable means foreign: start over

    def log_hash(self, key: str, path: Path) -> str:
        st = path.stat()
        prev = self.trips.get(key, {})
        if prev.get("size") == st.st_size and prev.get("mtime_ns") == st.st_mtime_ns and prev.get("log_sha256"):
            return prev["log_sha256"]
        return sha256_of(path)

    def is_done(self, key: str, log_sha: str, cfg_sha: str, out: Path) -> bool:
        """Done: ok with this log and config, and every output the trip wrote still there at
        its size (an entry without the list, from an older vehest, is redone)."""
        e = self.trips.get(key)
        if not (e and e.get("status") == "ok" and e.get("log_sha256") == log_sha
                and e.get("config_sha256") == cfg_sha and isinstance(e.get("outputs"), dict) and e["outputs"]):
            return False
        for name, size in e["outputs"].items():
            p = out / name
            if p.is_symlink() or not p.is_file() or p.stat().st_size != size:
                return False
        return True

    def put(self, key: str, entry: dict) -> None:
        self.trips[key] = entry
        text = json.dumps({"schema": SCHEMA, "trips": self.trips}, indent=1, sort_keys=True)
        atomic_write_bytes(self.path, lambda tmp: Path(tmp).write_text(text))
