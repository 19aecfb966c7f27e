"""The config a command runs with: found, loaded and validated once, its pipeline parsed once.

``find(explicit, near)`` says which file a command uses, in this order (the first that exists):

1. ``-c FILE``;
2. ``$VEHEST_CONFIG``;
3. ``vehest.yaml`` in the log's folder or the nearest parent folder that has one;
4. ``./vehest.yaml``;
5. the built-in default: ``configs/default.yaml`` of the source tree vehest runs from (the demo
   bus's DBC, the default pipeline and terrain model); the config-less defaults when vehest
   was installed without its source tree.  ``ingest`` and ``info`` skip this step: there
   ``--dbc`` with no config means every signal of the DBC.

``load(path)`` is what every command (and every batch worker) calls: the YAML file, or the
config-less defaults when no file is given; the pipeline's steps are validated now, so a bad
step fails before any log is read.
"""

from __future__ import annotations

import os
from pathlib import Path

from typing import TYPE_CHECKING

from ..errors import ConfigError

if TYPE_CHECKING:
    from ..config import Config


BUILTIN = Path(__file__).resolve().parents[2] / "configs" / "default.yaml"
NAME = "vehest.yaml"


def find(explicit: str | Path | None, near: str | Path | None = None, builtin: bool = True) -> tuple[Path | None, str]:
    """``(config file or None, how it was found)`` (module docstring).  ``builtin=False``
    (``ingest``, ``info``): no built-in default, so ``--dbc`` alone still decodes every signal."""
    if explicit:
        return Path(explicit), "-c"
    env = os.environ.get("VEHEST_CONFIG")
    if env:
        return Path(env), "$VEHEST_CONFIG"
    if near is not None and "://" not in str(near):
        start = Path(near).resolve()
        for d in ([start] if start.is_dir() else []) + list(start.parents):
            if (d / NAME).is_file():
                return d / NAME, f"the nearest {NAME} to {Path(near).name}"
    if (Path.cwd() / NAME).is_file():
        return Path.cwd() / NAME, f"./{NAME}"
    if builtin and BUILTIN.is_file():
        return BUILTIN, "the built-in default"
    return None, "the built-in defaults (no config file)"


def load(path: str | Path | None) -> Config:
    from ..config import config_from_dict, load_config

    cfg = load_config(path) if path else config_from_dict({}, source="(no config)")
    validate_pipeline(cfg, str(path) if path else "(no config)")
    return cfg


def validate_pipeline(cfg: Config, source: str = "config") -> None:
    """Parse ``cfg.pipeline`` now (it is kept on the config), naming the file in errors."""
    if cfg.pipeline is None:
        return
    try:
        from ..pipeline import parse_pipeline  # scipy and the step models: not for info / ingest

        parse_pipeline(cfg)
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None


def meta_config(meta: dict, name: str) -> tuple[Config, str] | None:
    """The config a trip table was ingested with (``meta["config"]``, kept in its metadata),
    its relative paths (the terrain model) resolved where that config file was; ``None`` when
    the table holds none.  Its DBC list is dropped: the table is decoded already."""
    stored = meta.get("config")
    if not isinstance(stored, dict):
        return None
    stored = dict(stored)
    stored["sources"] = {**(stored.get("sources") or {}), "dbc": []}
    where = meta.get("config_path")
    source = f"{name}'s own config" + (f" (ingested with {where})" if where else "")
    from ..config import config_from_dict

    cfg = config_from_dict(stored, source=source)
    cfg.path = Path(where) if where else Path.cwd() / "(table config)"
    validate_pipeline(cfg, source)
    return cfg, source


def table_config(path: str | Path) -> tuple[Config, str] | None:
    """``meta_config`` of a parquet trip table's metadata (read without its data)."""
    import json

    import pyarrow.parquet as pq

    from ..io.tripfile import META_KEY

    try:
        raw = (pq.read_schema(path).metadata or {}).get(META_KEY)
        meta = json.loads(raw) if raw else {}
    except Exception:  # not a readable table: the reader says so with its own message
        return None
    found = meta_config(meta, Path(path).name)
    if found and not meta.get("config_path"):
        found[0].path = Path(path).resolve().with_name("(table config)")
    return found
