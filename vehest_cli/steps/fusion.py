"""``fusion``: one total mass from the estimates of the steps before it, with a consistency
test (``estimators/fusion.py``).  The pipeline appends it last when the config does not place
it; placed explicitly, it fuses what ran before it.

    - fusion: {unsprung_sd_kg: 10, z: 2.58, sprung_model_rel_sd: 0.05, combine: select}
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from ..estimators.fusion import FusionSettings, fuse, inconsistent_sprung
from ..flags import Flag
from .base import Step, StepOptions, StepResult


class FusionOptions(StepOptions):
    sprung_model_rel_sd: float = Field(FusionSettings.sprung_model_rel_sd, ge=0, description="extra relative sd of the suspension input as a total mass (the ride models' shared low "
                                       "reading on randomised vehicles; estimators/fusion.py)")
    unsprung_sd_kg: float = Field(FusionSettings.unsprung_sd_kg, ge=0, description="uncertainty of the configured unsprung mass")
    z: float = Field(FusionSettings.z, gt=0, description="consistency limit in sigma (2.58: 99 %)")
    combine: Literal["select", "inverse_variance"] = Field(
        FusionSettings.combine, description="select: the better-supported method alone, the other a check (the "
        "default: averaging in a biased input moved the answer on randomised vehicles); inverse_variance: their "
        "weighted mean when they agree")


class FusionStep(Step):
    name = "fusion"
    Options = FusionOptions

    def default(self, channels):
        return [FusionOptions()]

    def run(self, trip, st: FusionOptions, context) -> StepResult:
        def order(group):
            keys = [(e.rank, i, k) for i, (k, e) in enumerate(context.estimates.items()) if e.group == group]
            return tuple(k for _, _, k in sorted(keys))

        sprung = {k: (e.result.value, e.result.std) for k, e in context.estimates.items() if e.group == "suspension"}
        for k, note in inconsistent_sprung(sprung, st.z).items():
            context.estimates[k].result.flag(Flag.INCONSISTENT_WITH_OTHERS, note)
        summaries = {k: e.result.summary() for k, e in context.estimates.items()}
        settings = FusionSettings(st.sprung_model_rel_sd, st.unsprung_sd_kg, st.z, st.combine)
        mass = fuse(summaries, context.vehicle.unsprung_mass_kg, settings, order("suspension"), order("powertrain"))
        return StepResult(mass=mass)
