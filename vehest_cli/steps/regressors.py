"""``rls`` and ``rtls``: recursive least squares and recursive total least squares on the
Lambda-filtered regressors (Pence et al., section 4; ``estimators/regressors.py``).

    - rls: {w_radps: 9.0, zeta: 0.7, forgetting: 1.0}
"""

from __future__ import annotations

from pydantic import AliasChoices, Field

from ..estimators.regressors import RegressorEstimator
from .sprung import SprungOptions, SprungStep


class RegressorOptions(SprungOptions):
    w_radps: float = Field(RegressorEstimator.w_radps, gt=0, validation_alias=AliasChoices("w_radps", "w"),
                           description="natural frequency of the Lambda filter")
    zeta: float = Field(RegressorEstimator.zeta, gt=0, description="damping ratio of the Lambda filter")
    forgetting: float = Field(RegressorEstimator.forgetting, gt=0, le=1, description="forgetting factor per sample (1: none)")


class RegressorStep(SprungStep):
    Options = RegressorOptions

    def __init__(self, kind: str, rank: int):
        self.name, self.rank = kind, rank

    def estimate(self, x, prior, st: RegressorOptions):
        return RegressorEstimator(x.geometry, self.name, st.w_radps, st.zeta, st.forgetting, prior.mass_mean,
                                  prior.damping_mean).run(x.t, x.zu, x.y, x.fs_hz, x.exclude)
