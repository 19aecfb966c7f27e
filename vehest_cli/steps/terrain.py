"""``terrain``: the terrain along the trip from the wheel accelerometers (Ward and Iagnemma;
``terrain/``), read again at the model's rate.

    - terrain: {model: terrain-model/, channels: [accel_z_fl], rate_hz: 500, optional: true}

The trip table is usually 100 Hz, which resolves road wavelengths only down to about 3 m at
30 m/s; the terrain chain needs the accelerometer near its sensor rate (0.5-7 cycles/m at 30
m/s is 15-175 Hz).  So the step asks ``context.read`` for just the accelerometers and the
speed at ``rate_hz`` (default: the model's; ``vehest estimate`` reads them in the same pass
over the log as the trip table, ``Step.reads``); a trip table given as parquet is used as it is,
and segments faster than its rate supports are ``unknown`` with the reason.
"""

from __future__ import annotations

from pathlib import Path

from pydantic import Field

from ..artifacts import ArtifactError
from ..errors import MissingChannelError
from ..terrain.model import model_reads
from ..terrain.run import TerrainResult, classify_columns, load_for_vehicle
from .base import Step, StepOptions, StepResult, StepUnavailable


class TerrainOptions(StepOptions):
    model: str = Field(description="terrain model folder (relative to the config file; resolved at load)")
    channels: list[str] | None = Field(None, description="wheel accelerometers; default: the model's")
    rate_hz: float | None = Field(None, gt=0, le=20_000, description="read rate; default: the model's")
    threshold: float | None = Field(None, gt=0, lt=1, description="probability below which a segment is unknown")
    change_m: float | None = Field(None, ge=0, le=1e7, description="mean distance between surface changes [m], the "
                                   "continuity prior that smooths the labels along the road; 0: each segment on "
                                   "its own; default: the model's (250 m)")


class TerrainStep(Step):
    name = "terrain"
    Options = TerrainOptions

    def needs(self, options) -> tuple[str, ...]:
        return ("speed",)

    def reads(self, options: TerrainOptions) -> list[tuple[list[str], float]]:
        """The model's accelerometers (or ``channels``) at its rate (or ``rate_hz``), from
        model.json alone; nothing when it cannot be read (``run`` then says why)."""
        try:
            channels, rate_hz = model_reads(Path(options.model))
        except ArtifactError:
            return []
        return [(list(options.channels or channels), float(options.rate_hz or rate_hz))]

    def run(self, trip, st: TerrainOptions, context) -> StepResult:
        try:
            model = load_for_vehicle(Path(st.model), context.vehicle)
            lacking = [c for c in (*(st.channels or model.channels), "speed") if c not in trip.columns]
            if lacking:  # said before the log is read again (and before the status line claims it)
                raise MissingChannelError(f"terrain: the trip has no {', '.join(lacking)} (the model reads "
                                          f"{', '.join(st.channels or model.channels)} and speed)")
            context.say("classifying terrain")
            res = classify_with(lambda ch, rate: context.read(ch, rate), Path(st.model), context.vehicle, st, model)
        except (MissingChannelError, ArtifactError) as exc:
            raise StepUnavailable(exc) from None
        return StepResult(terrain=res, warnings=list(res.notes))


def classify_with(read, model_path: Path, vehicle, st: TerrainOptions, model=None) -> TerrainResult:
    """Load the model (unless given), read its channels with ``read(channels, rate_hz)``, classify."""
    model = model or load_for_vehicle(model_path, vehicle)
    if st.threshold is not None:
        model.threshold = st.threshold
    if st.change_m is not None:
        model.change_m = st.change_m
    channels = st.channels or model.channels
    cols, rate, source = read(list(channels), st.rate_hz or model.rate_hz)
    return classify_columns(model, model_path, cols, rate, source, channels)
