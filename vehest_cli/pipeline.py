"""The estimation pipeline: the config's ``pipeline:`` steps over a trip, in YAML order.

Steps (YAML, in order; each entry names one step of the registry, ``steps/__init__.py``)::

    pipeline:
      - prefilter: {cutoff_hz: 5, zeta: 0.7, rate_hz: 100, bias_tau_s: 20}
      - pc_ml: {order: 4, p: auto}        # keys get the suffix _pitch with order 4
      - rls: {w_radps: 9.0}
      - longitudinal: {model: physical}
      - terrain: {model: terrain-model, optional: true}
      - fusion: {}                        # appended last when not given

``- {estimator: pc_ml, order: 4}`` (the first releases' shape) means the same as
``- pc_ml: {order: 4}``, and ``optional`` may stand beside the step's name
(``- {terrain: {model: m}, optional: true}``).  Each step's options are checked against that
step's own pydantic model, so a typo is an error naming the step
(``pipeline[1].pc_ml.pp: unknown key (did you mean p?)``).  Without a ``pipeline:`` section the
default pipeline runs: every registered step whose ``default(channels)`` says it applies to
the trip's channels, in registry order.

``optional`` is handled here, once: a step that cannot run on this trip (``StepUnavailable``:
a missing channel, an unusable model) is skipped with a warning when optional, and fails the
trip otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from pydantic import ValidationError

from .config import Config, _format_validation_error
from .errors import ConfigError
from .steps import STEPS
from .steps.base import Estimate, Step, StepContext, StepOptions, StepUnavailable
from .vehicles import closest_key

PATH_OPTIONS = ("model",)  # options that name a file or folder, relative to the config file


@dataclass
class PlannedStep:
    step: Step
    options: StepOptions
    where: str  # "pipeline[3]" or "default pipeline"

    @property
    def label(self) -> str:
        return self.step.label(self.options)


@dataclass
class PipelineResult:
    estimates: dict[str, Estimate] = field(default_factory=dict)
    terrain: object = None
    mass: dict | None = None
    warnings: list[str] = field(default_factory=list)
    ran: list[str] = field(default_factory=list)  # labels of the steps that ran, in order
    skipped: list[str] = field(default_factory=list)

    @property
    def results(self) -> dict:
        """key -> EstimateResult, in the order the steps produced them."""
        return {k: e.result for k, e in self.estimates.items()}


def _normalise(item, where: str) -> tuple[str, dict]:
    """One YAML entry -> (step name, options mapping), from any of the accepted shapes."""
    if not isinstance(item, dict):
        raise ConfigError(f"{where}: a step is a mapping, e.g. {{pc_ml: {{order: 4}}}}")
    if "estimator" in item:
        name = item["estimator"]
        return str(name), {k: v for k, v in item.items() if k != "estimator"}
    names = [k for k in item if k in STEPS]
    if len(names) != 1:
        unknown = [k for k in item if k != "optional"]

        hint = closest_key(unknown[0], STEPS) if unknown else ""
        raise ConfigError(f"{where}: expected one step name{(' (got ' + ', '.join(map(str, unknown)) + ')') if unknown else ''}"
                          f"{hint}; known: {', '.join(STEPS)}")
    name = names[0]
    body = item[name]
    if body is not None and not isinstance(body, dict):
        raise ConfigError(f"{where}.{name}: options are a mapping, e.g. {{{name}: {{optional: true}}}}")
    return name, {**(body or {}), **{k: v for k, v in item.items() if k != name}}


def _resolve_paths(options: dict, base_dir: Path | None) -> dict:
    out = dict(options)
    for key in PATH_OPTIONS:
        v = out.get(key)
        if isinstance(v, str) and v != "physical" and base_dir is not None and not Path(v).is_absolute():
            out[key] = str(base_dir / v)
    return out


def parse_step(item, where: str, base_dir: Path | None = None) -> PlannedStep:
    name, raw = _normalise(item, where)
    step = STEPS.get(name)
    if step is None:
        raise ConfigError(f"{where}: unknown step '{name}'{closest_key(name, STEPS)} (known: {', '.join(STEPS)})")
    try:
        options = step.Options.model_validate(_resolve_paths(raw, base_dir))
    except ValidationError as exc:
        raise ConfigError(_format_validation_error(exc, f"{where}.{name}", step.Options).replace(f"{where}.{name}: ",
                                                                                    f"{where}.{name}.", 1)) from None
    return PlannedStep(step, options, where)


def parse_pipeline(cfg: Config, channels=None) -> list[PlannedStep]:
    """The validated steps of ``cfg.pipeline``, with a fusion step last unless placed; without
    ``pipeline:``, the default pipeline for ``channels`` (the trip's)."""
    if cfg.pipeline is None:
        return default_pipeline(channels or [])
    cached = getattr(cfg, "_planned", None)
    if cached is not None:
        return cached
    planned = [parse_step(item, f"pipeline[{i}]", cfg.base_dir) for i, item in enumerate(cfg.pipeline)]
    if not any(p.step.name == "fusion" for p in planned):
        planned.append(PlannedStep(STEPS["fusion"], STEPS["fusion"].Options(), "(appended fusion)"))
    cfg._planned = planned  # parsed once per config
    return planned


def default_pipeline(channels) -> list[PlannedStep]:
    out = []
    for step in STEPS.values():
        for options in step.default(set(channels)) or []:
            out.append(PlannedStep(step, options, "default pipeline"))
    return out


def run_pipeline(trip, steps: list[PlannedStep], context: StepContext) -> PipelineResult:
    """Run ``steps`` over ``trip`` in order; ``context`` carries the vehicle, the reader and the
    estimates so far."""
    out = PipelineResult()
    skipped: dict[str, list[str]] = {}  # reason -> the steps it skipped: one warning per reason
    for ps in steps:
        context.say(f"running: {ps.label}")
        try:
            res = ps.step.run(trip, ps.options, context)
        except StepUnavailable as exc:
            if not ps.options.optional:
                raise exc.error from None
            skipped.setdefault(" ".join(str(exc).split()), []).append(ps.label)
            out.skipped.append(ps.label)
            continue
        out.ran.append(ps.label)
        for key, est in res.estimates.items():
            k = key if key not in context.estimates else f"{key}_{len(context.estimates)}"
            context.estimates[k] = est
        if res.terrain is not None:
            out.terrain = res.terrain
        if res.mass is not None:
            out.mass = res.mass
        out.warnings.extend(res.warnings)
    out.warnings[:0] = [f"{', '.join(labels)} skipped (optional): {why}" for why, labels in skipped.items()]
    out.estimates = dict(context.estimates)
    return out


def run_config(trip, cfg: Config, reader=None, status=None) -> PipelineResult:
    """The config's pipeline (or the default one for the trip's channels) over ``trip`` (a
    ``TripTable``): what ``vehest estimate`` runs between reading and writing.  ``reader``:
    ``context.read`` for steps that read the log again (``None``: they are unavailable)."""
    steps = parse_pipeline(cfg, trip.channels)
    context = StepContext(vehicle=cfg.vehicle, base_dir=cfg.base_dir, reader=reader, status=status)
    return run_pipeline(trip, steps, context)
