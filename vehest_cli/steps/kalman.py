"""``ekf`` and ``ukf``: joint state and parameter Kalman filters on the 2nd-order model
(Pence et al., section 4; ``estimators/kalman.py``, filterpy).

    - ekf: {r_m2ps4: 0.2, q_param_rel_per_s: 1e-5, p_param_rel: 0.02}
"""

from __future__ import annotations

from pydantic import AliasChoices, Field

from ..estimators.kalman import KalmanEstimator
from .sprung import SprungOptions, SprungStep


class KalmanOptions(SprungOptions):
    r_m2ps4: float = Field(KalmanEstimator.r_m2ps4, gt=0, validation_alias=AliasChoices("r_m2ps4", "r"),
                           description="measurement noise variance [(m/s^2)^2]; model error counts here too")
    q_param_rel_per_s: float = Field(KalmanEstimator.q_param_rel_per_s, ge=0, validation_alias=AliasChoices("q_param_rel_per_s", "q_param"),
                                     description="relative random-walk variance of the parameters per second")
    p_param_rel: float = Field(KalmanEstimator.p_param_rel, gt=0, validation_alias=AliasChoices("p_param_rel", "p_param"),
                               description="initial relative std of the parameters")


class KalmanStep(SprungStep):
    Options = KalmanOptions

    def __init__(self, kind: str, rank: int):
        self.name, self.rank = kind, rank

    def estimate(self, x, prior, st: KalmanOptions):
        return KalmanEstimator(x.geometry, self.name, prior.mass_mean, prior.damping_mean, st.r_m2ps4,
                               q_param_rel_per_s=st.q_param_rel_per_s, p_param_rel=st.p_param_rel).run(
            x.t, x.zu, x.y, x.fs_hz, x.exclude)
