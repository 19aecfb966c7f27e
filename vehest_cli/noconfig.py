"""The config of a command run with none, without pydantic.

``vehest info LOG`` and ``vehest ingest LOG --dbc FILE`` with no ``-c``, no ``$VEHEST_CONFIG``
and no ``vehest.yaml`` read the log
with ``config.Config()``'s defaults: no DBC (unless ``--dbc``), no channel mapping, the default
``sources:`` and ``resample:``.  Importing pydantic and building the config's models costs
0.1-0.3 s of a command that otherwise takes about as long (``benchmarks/bench_startup.py``), so
this module holds those defaults as plain frozen dataclasses.  They are not a second schema:
``tests/test_noconfig.py`` holds them equal to ``Config()``'s, field by field, and anything
that needs more than reading (an override such as ``--j1939``) turns this into the real,
validated ``Config`` first (:meth:`NoConfig.full`).
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType


@dataclass(frozen=True)
class NoSources:
    dbc: tuple = ()
    mcap_time: str = "log_time"
    buses: tuple | None = None
    j1939: bool | None = None


@dataclass(frozen=True)
class NoResample:
    rate_hz: float = 100.0
    max_gap_s: float = 0.5
    duplicates: str = "keep_last"


class NoConfig:
    """``Config()`` as the readers see it (``sources``, ``channels``, ``resample``, ``path``;
    ``model_dump`` for a trip table's metadata)."""

    path = None
    pipeline = None
    base_dir = None

    def __init__(self) -> None:
        self.sources = NoSources()
        self.resample = NoResample()
        self.channels = MappingProxyType({})
        self._found_by: str | None = None

    def full(self):
        """The real ``Config`` with the same (default) values, validated."""
        from .config import config_from_dict

        cfg = config_from_dict({}, source="(no config)")
        cfg._found_by = self._found_by
        return cfg

    def model_dump(self, **_kw) -> dict:
        """What a trip table records as the config it was ingested with: none, ``{}`` (which
        validates back to these defaults, ``jobs/configs.meta_config``)."""
        return {}

    def with_overrides(self, changes: dict, source: str = "command line"):
        """As ``Config.with_overrides``: validated, so a real ``Config``."""
        return self.full().with_overrides(changes, source)
