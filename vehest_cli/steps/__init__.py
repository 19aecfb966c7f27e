"""The pipeline steps, by the name a ``pipeline:`` entry uses.  The registry's order is the
default pipeline's order (``pipeline.default_pipeline``).

Adding a step: one module here with its options model and a :class:`~.base.Step` subclass,
and one line below (``docs/architecture.md``, "How to add a step").
"""

from __future__ import annotations

from .base import Step
from .exact_ml import ExactMlStep
from .fusion import FusionStep
from .kalman import KalmanStep
from .longitudinal import LongitudinalStep
from .pc_ml import PcMlStep
from .prefilter import PrefilterStep
from .regressors import RegressorStep
from .terrain import TerrainStep

STEPS: dict[str, Step] = {s.name: s for s in (
    PrefilterStep(),
    PcMlStep(),
    ExactMlStep(),
    RegressorStep("rls", rank=7),
    RegressorStep("rtls", rank=6),
    KalmanStep("ekf", rank=4),
    KalmanStep("ukf", rank=5),
    LongitudinalStep(),
    TerrainStep(),
    FusionStep(),
)}


def register(step: Step) -> Step:
    """Add a step under ``step.name`` (a plug-in or a test's toy step); returns it."""
    if step.name in STEPS:
        raise ValueError(f"a step named '{step.name}' is registered already")
    STEPS[step.name] = step
    return step


__all__ = ["STEPS", "Step", "register"]
