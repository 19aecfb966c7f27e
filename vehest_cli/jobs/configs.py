"""The config a command runs with: loaded and validated once, its pipeline parsed once.

``load(path)`` is what every command (and every batch worker) calls: the YAML file, or the
built-in defaults when no file is given; the pipeline's steps are validated now, so a bad
step fails before any log is read.
"""

from __future__ import annotations

from pathlib import Path

from ..config import Config, config_from_dict, load_config
from ..errors import ConfigError
from ..pipeline import parse_pipeline


def load(path: str | Path | None) -> Config:
    cfg = load_config(path) if path else config_from_dict({}, source="(no config)")
    validate_pipeline(cfg, str(path) if path else "(no config)")
    return cfg


def validate_pipeline(cfg: Config, source: str = "config") -> None:
    """Parse ``cfg.pipeline`` now (it is kept on the config), naming the file in errors."""
    if cfg.pipeline is None:
        return
    try:
        parse_pipeline(cfg)
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None
