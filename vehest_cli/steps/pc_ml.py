"""``pc_ml``: polynomial-chaos maximum likelihood (Pence et al., section 3;
``estimators/pc_ml.py``), at a fixed truncation order ``p`` with a ``p + 2`` check, or raising
``p`` (3, 5, 7, 9) until the estimate stops moving (the paper's advice) or the exact likelihood
of the answer stops improving; the best-fitting order is kept (:func:`auto_order`).

    - pc_ml: {order: 4, p: auto, p_tolerance: 0.01}
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from ..estimators.exact_ml import ExactMlEstimator
from ..estimators.pc_ml import PcMlEstimator
from ..flags import Flag
from .sprung import OrderOptions, SprungStep

AUTO_ORDERS = (3, 5, 7, 9)
CHECK_MOVE_LIMIT = 0.02  # a fixed p whose p + 2 check moves the estimate more: truncation_unresolved


class PcMlOptions(OrderOptions):
    p: int | Literal["auto"] = Field("auto", description="PC truncation order 1..9, or auto: 3, 5, 7, 9 until "
                                     "the estimate moves less than p_tolerance")
    p_tolerance: float = Field(0.01, gt=0, description="relative move that stops the auto order")
    check_order: bool = Field(True, description="fixed p: also run p + 2 and report how far the estimate moves")

    @model_validator(mode="after")
    def _p_range(self):
        if self.p != "auto" and not 1 <= int(self.p) <= 9:
            raise ValueError("p must be 1..9 or 'auto'")
        return self


class PcMlStep(SprungStep):
    name = "pc_ml"
    Options = PcMlOptions
    rank, rank_pitch = 1, 0

    def default(self, channels):
        first = super().default(channels)
        return first + [PcMlOptions(order=4)] if first else []

    def estimate(self, x, prior, st: PcMlOptions):
        t, u, y, fs, exclude = x.t, x.u(st.order), x.y, x.fs_hz, x.exclude

        def run(p):
            return PcMlEstimator(x.geometry, prior, order=st.order, p=p).run(t, u, y, fs, exclude)

        if st.p != "auto":
            res = run(int(st.p))
            if st.check_order and res.value is not None:
                hi = run(int(st.p) + 2)
                if hi.value is not None:
                    moved = (hi.value - res.value) / res.value
                    note = f"truncation check: p={int(st.p) + 2} moves the estimate by {100 * moved:+.1f} %"
                    if abs(moved) > CHECK_MOVE_LIMIT:
                        res.flag(Flag.TRUNCATION_UNRESOLVED, note + " - raise p")
                    else:
                        res.notes.append(note)
                    res.final_extras["pc_order_check_pct"] = 100 * moved
            return res
        return auto_order(x, prior, st, run)


def exact_cost(x, prior, order: int, mass_kg: float, damping_nspm: float) -> float:
    """The exact model's output-error cost ``J = sum (y - yhat(m, C))^2`` at one point (no
    polynomial truncation; ``estimators/exact_ml.py``): the likelihood each order's answer is
    judged by."""
    return ExactMlEstimator(x.geometry, prior, order=order).cost_at(mass_kg, damping_nspm, x.t, x.u(order), x.y,
                                                                    x.fs_hz, exclude=x.exclude)


def auto_order(x, prior, st, run):
    """``p: auto``: raise the PC order through ``AUTO_ORDERS`` and keep the answer whose exact
    likelihood is best.  Each order's estimate ``(m_p, C_p)`` is scored by the exact model's
    cost at that point (:func:`exact_cost`); the search stops when the estimate moves less than
    ``p_tolerance`` (converged), when a higher order's answer fits the data no better than the
    best so far (the likelihood stopped improving), or at the last order (``truncation_unresolved``
    if still moving).  The order kept is the best-fitting one run, so ``auto`` can never report
    an answer that fits worse than a lower order's."""
    history, results = [], {}
    reason = f"reached p={AUTO_ORDERS[-1]}"
    failed = None
    for p in AUTO_ORDERS:
        nxt = run(p)
        if nxt.value is None:
            if not results:  # a low order can fail where a higher one fits: try the next
                failed = nxt
                continue
            reason = f"p={p} gave no estimate"
            break
        damping = nxt.final_extras.get("damping_nspm", prior.damping_mean)
        cost = exact_cost(x, prior, st.order, nxt.value, damping)
        history.append((p, nxt.value, cost))
        results[p] = nxt
        if len(history) > 1:
            prev_best = min(h[2] for h in history[:-1])
            moved = abs(nxt.value - history[-2][1]) / abs(history[-2][1])
            if moved <= st.p_tolerance:
                reason = f"converged: p={p} moved the estimate {100 * moved:.1f} % (p_tolerance " \
                         f"{100 * st.p_tolerance:g} %)"
                break
            if cost >= prev_best:
                reason = f"the likelihood stopped improving at p={p}"
                break
    if not history:
        return failed
    best_p, best_value, best_cost = min(history, key=lambda h: h[2])
    res = results[best_p]
    j0 = history[0][2]
    steps = ", ".join(f"p={p}: {v:.0f} kg (exact cost {c / j0:.4f})" for p, v, c in history)
    note = f"truncation order auto: {steps}; {reason}; kept p={best_p}, the best exact likelihood"
    moved = (history[-1][1] - history[-2][1]) / history[-2][1] if len(history) > 1 else 0.0
    if reason.startswith("reached") and abs(moved) > st.p_tolerance:
        res.flag(Flag.TRUNCATION_UNRESOLVED, note + f" - still moving at p={AUTO_ORDERS[-1]}")
    else:
        res.notes.append(note)
    res.final_extras["pc_order"] = float(best_p)
    res.final_extras["pc_order_check_pct"] = 100 * moved
    res.details["pc_order_search"] = {"orders": [h[0] for h in history], "values_kg": [h[1] for h in history],
                                      "exact_cost_rel": [h[2] / j0 for h in history], "kept": best_p,
                                      "stopped": reason}
    return res
