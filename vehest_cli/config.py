"""The YAML config: pydantic models, validated once at load.

Layout (``../shared/docs/DESIGN.md`` section 2)::

    vehicle:   vehicle parameters, typed (``vehicles.py``): a preset merged under your values
    sources:   dbc files, MCAP time base, bus filter, J1939 matching
    channels:  canonical name -> {signal: MSG.SIG [, bus: N]} | {topic: /t, field: a.b.z}
               | {mdf_channel: NAME [, mdf_group: N]}
    resample:  rate_hz, max_gap_s
    pipeline:  ordered steps (used by ``vehest estimate``)
    outputs:   writer options

Paths inside the file are relative to the file, resolved once at load (``sources.dbc`` here;
the model folders of pipeline steps when the pipeline is parsed, against ``Config.base_dir``).
Errors name the key path, e.g. ``resample.rate_hz: Input should be greater than 0``.  Unknown
keys are errors naming the closest valid key (typos).  The ``pipeline:`` steps are validated
by the steps' own option models (``pipeline.parse_pipeline``), which sit above this module:
``jobs/configs.py`` loads a config and parses its pipeline once, for every command.

A command-line option that stands in for a config value goes through :meth:`Config.with_overrides`,
so it is validated like the file (``--rate 0`` is refused as ``resample.rate_hz`` would be).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, ValidationError, field_validator, model_validator

from . import yamlsafe
from .channels import CANONICAL, canonical, unit_conversion
from .errors import ConfigError
from .smallfiles import read_regular
from .vehicles import VehicleConfig, closest_key


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class ChannelMap(_Strict):
    """Where one canonical channel comes from, and how to convert it to SI."""

    signal: str | None = Field(None, description="DBC 'MESSAGE.SIGNAL'")
    bus: int | None = Field(None, ge=0, description="restrict to this bus channel (1-based, as in CANoe)")
    source_address: int | None = Field(None, ge=0, le=255, description="J1939: only frames from this sender "
                                       "(the id's low byte), when several ECUs send the parameter group")
    topic: str | None = Field(None, description="MCAP topic")
    field: str | None = Field(None, description="dotted field path inside the topic's message, e.g. linear_acceleration.z")
    mdf_channel: str | None = Field(None, description="channel name in an MF4 file of decoded signals (CANape, INCA)")
    mdf_group: int | None = Field(None, ge=0, description="the MF4 data group holding mdf_channel, when several do")
    unit: str | None = Field(None, description="unit of the source; default: the DBC signal's unit, else SI")
    scale: float = 1.0
    offset: float = 0.0
    invert: bool = False
    required: bool = Field(True, description="false: a log without this source just lacks the channel (a warning)")

    @model_validator(mode="after")
    def _one_source(self) -> "ChannelMap":
        if sum(x is not None for x in (self.signal, self.topic, self.mdf_channel)) != 1:
            raise ValueError("give exactly one of 'signal' (DBC MESSAGE.SIGNAL), 'topic' (+ 'field') or "
                             "'mdf_channel' (an MF4 channel name)")
        if self.source_address is not None and self.signal is None:
            raise ValueError("'source_address' goes with 'signal' (a J1939 parameter group)")
        if self.mdf_group is not None and self.mdf_channel is None:
            raise ValueError("'mdf_group' goes with 'mdf_channel'")
        if self.signal is not None and self.signal.count(".") != 1:
            raise ValueError(f"signal must be 'MESSAGE.SIGNAL', got '{self.signal}'")
        if self.topic is not None and not self.field:
            raise ValueError("a 'topic' source needs a 'field' path, e.g. linear_acceleration.z")
        if self.unit is not None:
            unit_conversion(self.unit)
        return self


class Sources(_Strict):
    dbc: list[Path] = Field(default_factory=list)
    mcap_time: Literal["log_time", "header"] = "log_time"
    buses: list[int] | None = Field(None, min_length=1, description="keep only frames from these bus channels (1-based)")
    j1939: bool | None = Field(None, description="match 29-bit ids by PGN, ignoring priority and source address; "
                               "null (the default): when a DBC says J1939 (ProtocolType J1939, or J1939PG frames)")


class Resample(_Strict):
    rate_hz: float = Field(100.0, gt=0, le=100_000)
    max_gap_s: float = Field(0.5, gt=0, le=3600)
    duplicates: Literal["error", "keep_last", "mean"] = "keep_last"


class Outputs(_Strict):
    trace_decimation: int = Field(1, ge=1)
    report: Literal["interactive", "static", "none"] = Field(
        "interactive", description="report.html's plots: interactive (zoomable, linked; Bokeh, inlined) or "
                                   "static (PNG images; smaller, and no script but the page's own); none: no "
                                   "report.html (a fleet nobody reads trip by trip; `vehest report OUTDIR` "
                                   "builds one later from the folder)")


class Config(_Strict):
    vehicle: VehicleConfig = Field(default_factory=VehicleConfig)
    sources: Sources = Field(default_factory=Sources)
    channels: dict[str, ChannelMap] = Field(default_factory=dict)
    resample: Resample = Field(default_factory=Resample)
    pipeline: list[dict[str, Any]] | None = None
    outputs: Outputs = Field(default_factory=Outputs)
    path: Path | None = Field(None, exclude=True, description="where the config was loaded from")
    _planned: Any = PrivateAttr(None)  # the parsed pipeline, set once by pipeline.parse_pipeline
    _found_by: str | None = PrivateAttr(None)  # how the command found this config (jobs/configs.find)

    @field_validator("channels")
    @classmethod
    def _canonical_names(cls, value: dict[str, ChannelMap]) -> dict[str, ChannelMap]:
        for name, mapping in value.items():
            try:
                ch = canonical(name)
            except KeyError as exc:
                raise ValueError(str(exc.args[0])) from None
            if mapping.unit is not None:
                unit_conversion(mapping.unit, ch.unit)
        return value

    @property
    def base_dir(self) -> Path | None:
        """The folder relative paths in the file refer to (``None``: built in, or from a dict)."""
        return self.path.parent if self.path else None

    def with_overrides(self, changes: dict, source: str = "command line") -> "Config":
        """A new config with ``changes`` (nested sections) merged in and validated again."""
        raw = _merge(self.model_dump(exclude={"path"}, exclude_unset=True, by_alias=False), changes)
        try:
            cfg = Config.model_validate(raw)
        except ValidationError as exc:
            raise ConfigError(_format_validation_error(exc, source)) from None
        cfg.path = self.path
        cfg._found_by = self._found_by
        return cfg


def _merge(base: dict, changes: dict) -> dict:
    out = dict(base)
    for k, v in changes.items():
        out[k] = _merge(out.get(k) or {}, v) if isinstance(v, dict) else v
    return out


def _fields_at(model: type[BaseModel] | None, loc: tuple) -> list[str]:
    """The field names of the model that ``loc`` (a validation error's path) points into."""
    for part in loc[:-1]:
        if model is None or isinstance(part, int):
            continue
        f = model.model_fields.get(str(part))
        if f is None:
            return []
        ann = f.annotation
        args = getattr(ann, "__args__", ()) or ()
        model = next((a for a in (ann, *args) if isinstance(a, type) and issubclass(a, BaseModel)), None)
    return list(model.model_fields) if model is not None else []


def _format_validation_error(exc: ValidationError, source: str, model: type[BaseModel] | None = None) -> str:
    """One line per error: ``source: key.path: message``; an unknown key names the closest
    valid one of the model it sits in (``model``: the validated model, default ``Config``)."""
    lines = []
    for err in exc.errors():
        loc = ".".join(str(p) if not isinstance(p, int) else f"[{p}]" for p in err["loc"]).replace(".[", "[")
        msg = err["msg"].removeprefix("Value error, ")
        if err["type"] == "extra_forbidden" and err["loc"]:
            msg = f"unknown key{closest_key(err['loc'][-1], _fields_at(model or Config, err['loc']))}"
        got = err.get("input")
        got_s = f", got {got!r}" if not isinstance(got, (dict, list)) and err["type"] != "missing" else ""
        lines.append(f"{source}: {loc or '(top level)'}: {msg}{got_s}")
    return "\n".join(lines)


def config_from_dict(raw: Any, source: str = "config", base_dir: Path | None = None) -> Config:
    """Validate an already-parsed config mapping; relative paths resolve against ``base_dir``."""
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise ConfigError(f"{source}: the top level must be a mapping of sections, got {type(raw).__name__}")
    try:
        cfg = Config.model_validate(raw)
    except ValidationError as exc:
        raise ConfigError(_format_validation_error(exc, source)) from None
    if base_dir is not None:
        cfg.sources.dbc = [p if p.is_absolute() else (base_dir / p) for p in cfg.sources.dbc]
    for p in cfg.sources.dbc:
        if not p.is_file():
            raise ConfigError(f"{source}: sources.dbc: file not found: {p}")
    return cfg


MAX_CONFIG_BYTES = 16 << 20  # a config is a few KB; more is not a config


def read_small_text(path: Path, what: str = "config", limit: int = MAX_CONFIG_BYTES) -> str:
    """A regular file of at most ``limit`` bytes, as UTF-8 text (``/dev/zero``, a FIFO or a
    folder is refused before anything is read)."""
    data = read_regular(path, limit, ConfigError, what)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"cannot read {what} {path}: not UTF-8 text (byte {exc.start})") from None


def load_config(path: str | Path) -> Config:
    """Load and validate a YAML config file (safe YAML with bounds, ``yamlsafe.py``)."""
    path = Path(path)
    raw = yamlsafe.load(read_small_text(path), str(path))
    cfg = config_from_dict(raw, source=str(path), base_dir=path.parent)
    cfg.path = path
    return cfg


__all__ = ["Config", "ChannelMap", "Sources", "Resample", "load_config", "config_from_dict", "CANONICAL"]
