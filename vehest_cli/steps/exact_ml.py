"""``exact_ml``: exact maximum likelihood over a (mass, damping) grid, the reference PC-ML
approximates (``estimators/exact_ml.py``).

    - exact_ml: {order: 2, n_mass: 41, n_damping: 21}
"""

from __future__ import annotations

from pydantic import Field

from ..estimators.exact_ml import ExactMlEstimator
from .sprung import OrderOptions, SprungStep


class ExactMlOptions(OrderOptions):
    n_mass: int = Field(ExactMlEstimator.n_mass, ge=5, le=401, description="grid points in mass (the filter runs n_mass x n_damping "
                        "models at once)")
    n_damping: int = Field(ExactMlEstimator.n_damping, ge=5, le=201, description="grid points in damping")


class ExactMlStep(SprungStep):
    name = "exact_ml"
    Options = ExactMlOptions
    rank, rank_pitch = 3, 2

    def estimate(self, x, prior, st: ExactMlOptions):
        return ExactMlEstimator(x.geometry, prior, order=st.order, n_mass=st.n_mass, n_damping=st.n_damping).run(
            x.t, x.u(st.order), x.y, x.fs_hz, x.exclude)
