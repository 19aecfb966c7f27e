"""The step contract: what every pipeline step is, gets and returns.

A step is one object in the ``STEPS`` registry (``steps/__init__.py``), under the name a
``pipeline:`` entry uses.  It declares

* ``Options``: its pydantic options model, the one place that holds its defaults, limits
  (units in the names) and docs; unknown keys are errors;
* ``needs(options)``: the trip channels it cannot run without (a step run without them raises
  ``StepUnavailable``: skipped with a warning when ``optional: true``, an error otherwise);
* ``default(channels)``: its options in the default pipeline (no ``pipeline:`` section) on a
  trip with these channels, or none;
* ``reads(options)``: the ``(channels, rate_hz)`` it will ask ``context.read`` for, when it can
  tell before the trip is read (the job then reads them in the same pass as the trip table);
* ``run(trip, options, context) -> StepResult``.

``pipeline.run_pipeline`` runs the steps in YAML order, handles ``optional`` in one place and
collects the results.  A step never imports ``io``: what it needs beyond the trip table it asks
the :class:`StepContext` (``context.read(channels, rate_hz)`` reads channels again at another
rate; ``context.estimates`` holds what earlier steps estimated).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, ClassVar, Protocol

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from ..errors import MissingChannelError
from ..estimators.base import EstimateResult
from ..flags import Flag


class StepOptions(BaseModel):
    """Base of every step's options: unknown keys are errors; ``optional`` is common to all."""

    model_config = ConfigDict(extra="forbid", populate_by_name=True)
    optional: bool = Field(False, description="skip (with a warning) when the trip lacks what the step needs")


class StepUnavailable(Exception):
    """Raised by a step that cannot run on this trip (a missing channel, an unusable model):
    an optional step is skipped with this message as its warning; a required one fails the
    trip with ``error`` (a ``VehestError`` with its exit code)."""

    def __init__(self, error: Exception):
        super().__init__(str(error))
        self.error = error


class Trip(Protocol):
    """What a step sees of the trip: aligned columns (``t`` [s] and canonical channels in SI),
    the grid rate and the table's metadata."""

    columns: dict[str, np.ndarray]
    rate_hz: float
    meta: dict


@dataclass
class Estimate:
    """One estimate as the pipeline keeps it: the result, and which fusion group it speaks for
    (``suspension``: a sprung mass; ``powertrain``: a total mass) with its rank in that group
    (0 best: the most trustworthy estimator of the group represents it in the fusion)."""

    result: EstimateResult
    group: str
    rank: int


@dataclass
class StepResult:
    """What a step returns.  ``estimates``: key -> :class:`Estimate` (keys unique across the
    pipeline; the pipeline suffixes duplicates); ``terrain``: a terrain result; ``mass``: the
    fused mass section (the fusion step); ``warnings``: lines for summary.json; ``flags``:
    step-level flags."""

    estimates: dict[str, Estimate] = field(default_factory=dict)
    terrain: Any = None
    mass: dict | None = None
    warnings: list[str] = field(default_factory=list)
    flags: list[Flag] = field(default_factory=list)


@dataclass
class StepContext:
    """What a step may use besides the trip.

    ``vehicle``: the typed ``vehicle:`` section; ``reader(channels, rate_hz)``: the job's way
    to read channels again at another rate, returning ``(columns, table rate, slowest source
    rate)``; ``status(text)``: progress line (optional); ``estimates``: everything earlier steps
    estimated, in order; ``state``: values a step leaves for the steps after it (the prefilter's
    options); ``cache``: derived arrays shared by steps (the conditioned accelerometers)."""

    vehicle: Any
    base_dir: Path | None = None
    reader: Callable[[list[str], float], tuple[dict, float, float | None]] | None = None
    status: Callable[[str], None] | None = None
    estimates: dict[str, Estimate] = field(default_factory=dict)
    state: dict = field(default_factory=dict)
    cache: dict = field(default_factory=dict)

    def read(self, channels: list[str], rate_hz: float) -> tuple[dict, float, float | None]:
        if self.reader is None:
            raise MissingChannelError("this trip cannot be read again (no log behind it)")
        return self.reader(list(channels), float(rate_hz))

    def say(self, text: str) -> None:
        if self.status is not None:
            self.status(text)

    def memo(self, key, compute: Callable[[], Any]):
        if key not in self.cache:
            self.cache[key] = compute()
        return self.cache[key]


class Step:
    """Base class of the registry's steps.  ``name``: the YAML name; ``Options``: the options
    model; ``label(options)``: what the status line and warnings call it."""

    name: ClassVar[str]
    Options: ClassVar[type[StepOptions]]

    def needs(self, options: StepOptions) -> tuple[str, ...]:
        return ()

    def label(self, options: StepOptions) -> str:
        return self.name

    def reads(self, options: StepOptions) -> list[tuple[list[str], float]]:
        """The ``(channels, rate_hz)`` this step will pass to ``context.read``, when it can say
        so before the trip is read; the job reads them in the same pass over the log as the
        trip table.  A guess that misses costs memory only: ``context.read`` then reads the
        log again."""
        return []

    def default(self, channels) -> StepOptions | None:
        """Options for the default pipeline (no ``pipeline:`` section) on a trip with
        ``channels``, or ``None`` when the step is not part of it there."""
        return None

    def run(self, trip: Trip, options: StepOptions, context: StepContext) -> StepResult:  # pragma: no cover
        raise NotImplementedError
