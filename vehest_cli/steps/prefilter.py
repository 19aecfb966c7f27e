"""``prefilter``: how the suspension accelerometers are conditioned for the sprung-mass steps
that follow it in the pipeline (Pence et al., section 5: gravity and bias removed, low-pass,
decimation), and which stretches are left out (hard braking and launches).

    - prefilter: {cutoff_hz: 5, zeta: 0.7, rate_hz: 100, bias_tau_s: 20, zero_phase: false}

The step itself computes nothing: it sets the conditioning for the sprung steps after it (a
sprung step before any prefilter uses these defaults), which compute it once per setting
(``steps/sprung.py``).
"""

from __future__ import annotations

from pydantic import AliasChoices, Field

from .base import Step, StepContext, StepOptions, StepResult


class PrefilterOptions(StepOptions):
    cutoff_hz: float = Field(5.0, gt=0, description="2nd-order low-pass corner")
    zeta: float = Field(0.7, gt=0, description="low-pass damping ratio")
    rate_hz: float = Field(100.0, gt=0, le=10_000, description="estimation rate after decimation")
    bias_tau_s: float = Field(20.0, gt=0, description="time constant of the gravity/bias removal")
    zero_phase: bool = False
    max_long_accel_mps2: float | None = Field(1.0, gt=0, validation_alias=AliasChoices(
        "max_long_accel_mps2", "max_long_accel"), description="leave out harder braking/acceleration (null: keep)")
    exclude_margin_s: float = Field(2.0, ge=0, description="also leave out this long around each such stretch")


STATE_KEY = "prefilter"


def current(context: StepContext) -> PrefilterOptions:
    """The prefilter options in force for a sprung step (the last prefilter before it)."""
    return context.state.get(STATE_KEY) or PrefilterOptions()


class PrefilterStep(Step):
    name = "prefilter"
    Options = PrefilterOptions

    def default(self, channels):
        return [PrefilterOptions()]

    def run(self, trip, options: PrefilterOptions, context: StepContext) -> StepResult:
        context.state[STATE_KEY] = options
        return StepResult()
