"""The flags an estimate, the fused mass or a step may carry: one documented name each.

They appear as lists of these names in ``summary.json`` (``estimates.<key>.flags`` and
``mass.flags``; the JSON Schema in ``vehest_cli/report/summary.schema.json`` lists the same names),
and the terminal table shows them.  Code compares against the enum, never against note text.
"""

from __future__ import annotations

from enum import Enum


class Flag(str, Enum):
    """``str`` values, so ``json.dumps`` writes the name and ``Flag("drift")`` reads it back."""

    INSUFFICIENT_EXCITATION = "insufficient_excitation"  # the data cannot support an estimate
    DIVERGED = "diverged"  # a Kalman filter left 0.2-5x its initial mass
    TRUNCATION_UNRESOLVED = "truncation_unresolved"  # PC-ML: raising p still moves the estimate
    TOO_LITTLE_DATA = "too_little_data"  # longitudinal: less selected driving than min_selected_s
    INTERVAL_TOO_WIDE = "interval_too_wide"  # relative std beyond max_relative_std: no number
    DRIFT = "drift"  # the two halves of the selected data disagree
    MODEL_MISMATCH = "model_mismatch"  # residuals too large for the force model
    IMPLAUSIBLE = "implausible"  # outside 0.6-2x the vehicle's nominal total mass
    NO_ESTIMATE = "no_estimate"  # fusion: no method produced a value
    METHODS_DISAGREE = "methods_disagree"  # fusion: suspension and powertrain disagree
    RIDE_CANNOT_WEIGH = "ride_cannot_weigh"  # springs whose rate follows the load: the ride frequency says nothing
    INCONSISTENT_WITH_OTHERS = "inconsistent_with_others"  # a sprung estimate outside the others' intervals

    def __str__(self) -> str:  # f-strings and joins give the name
        return self.value


DESCRIPTIONS = {
    Flag.INSUFFICIENT_EXCITATION: "the road excited the suspension too little for an estimate",
    Flag.DIVERGED: "the filter diverged; tune r and q_param",
    Flag.TRUNCATION_UNRESOLVED: "a higher polynomial-chaos order still moves the estimate; raise p",
    Flag.TOO_LITTLE_DATA: "too little valid driving was selected",
    Flag.INTERVAL_TOO_WIDE: "the interval is too wide to report a value",
    Flag.DRIFT: "the estimate drifts across the trip",
    Flag.MODEL_MISMATCH: "data and force model disagree",
    Flag.IMPLAUSIBLE: "the value is implausible for this vehicle",
    Flag.NO_ESTIMATE: "no estimator produced a value",
    Flag.METHODS_DISAGREE: "suspension and powertrain estimates disagree",
    Flag.RIDE_CANNOT_WEIGH: "the spring rate grows almost as fast as the load: the ride cannot tell the mass",
    Flag.INCONSISTENT_WITH_OTHERS: "this estimate disagrees with the other sprung estimators beyond their intervals",
}


def describe(flag: str) -> str:
    """A flag's name in words (an unknown name as it is)."""
    try:
        return DESCRIPTIONS[Flag(flag)]
    except ValueError:
        return str(flag)
