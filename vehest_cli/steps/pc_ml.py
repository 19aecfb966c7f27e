"""``pc_ml``: polynomial-chaos maximum likelihood (Pence et al., section 3;
``estimators/pc_ml.py``), at a fixed truncation order ``p`` with a ``p + 2`` check, or raising
``p`` (3, 5, 7, 9) until the estimate stops moving (the paper's advice) or the exact likelihood
of the answer stops improving; the best-fitting order is kept (:func:`auto_order`); then again
on a prior narrowed around that answer, kept where it fits better (:func:`zoom`).

    - pc_ml: {order: 4, p: auto, p_tolerance: 0.01, zoom: true}
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from ..errors import ConfigError
from ..estimators.exact_ml import ExactMlEstimator
from ..estimators.pc_ml import PcMlEstimator
from ..flags import Flag
from ..models.base_excitation import Prior
from .sprung import OrderOptions, SprungStep

AUTO_ORDERS = (3, 5, 7, 9)
CHECK_MOVE_LIMIT = 0.02  # a fixed p whose p + 2 check moves the estimate more: truncation_unresolved


class PcMlOptions(OrderOptions):
    p: int | Literal["auto"] = Field("auto", description="PC truncation order 1..9, or auto: 3, 5, 7, 9 until "
                                     "the estimate moves less than p_tolerance")
    p_tolerance: float = Field(0.01, gt=0, description="relative move that stops the auto order")
    check_order: bool = Field(True, description="fixed p: also run p + 2 and report how far the estimate moves")
    zoom: bool = Field(True, description="p: auto: expand again on a prior narrowed around the first answer "
                       "(mass +-20 %) and keep it when its exact likelihood is better")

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
        """The estimate with its trace.  The order search's and the zoom's candidates are run
        for their final point only (``PcMlEstimator.trace=False``: the same value, std and
        damping); the one kept is run again for its trace, with what the search said of it."""
        t, u, y, fs, exclude = x.t, x.u(st.order), x.y, x.fs_hz, x.exclude
        made = {}  # id(result) -> (result, prior, p) of each candidate (the result held: its id stays its own)

        def run_on(pr):
            def run_p(p):
                res = PcMlEstimator(x.geometry, pr, order=st.order, p=p, trace=False).run(t, u, y, fs, exclude)
                made[id(res)] = (res, pr, p)
                return res
            return run_p

        run = run_on(prior)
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
        else:
            res = auto_order(x, prior, st, run)
            res = zoom(x, prior, st, run_on, res) if st.zoom else res
        if res is None or id(res) not in made:
            return res
        _, pr, p = made[id(res)]
        full = PcMlEstimator(x.geometry, pr, order=st.order, p=p).run(t, u, y, fs, exclude)
        if (full.value, full.std) != (res.value, res.std):  # the same sums: cannot differ
            raise RuntimeError(f"pc_ml: the traced run ({full.value}, {full.std}) differs from its candidate's "
                               f"({res.value}, {res.std})")
        full.notes, full.flags, full.details = res.notes, res.flags, res.details
        full.final_extras.update(res.final_extras)
        return full


ZOOM_MASS = 0.2  # the narrowed prior: the first answer's mass +-20 %
ZOOM_DAMPING = 0.6  # and its damping +-60 % (the damping is poorly identified)
ZOOM_ROUNDS = 3  # re-centred on each better answer that moved more than p_tolerance


def zoom(x, prior, st, run_on, res):
    """The polynomial-chaos expansion again on a prior narrowed around ``res`` (vehest's
    addition to Pence et al.).  On the prior's full width (a preset's is +-50 % of its mean) a
    truncation order of 9 can still be far from the exact likelihood's answer: on the
    randomised light trucks of ``bench_sprung_random.py``'s tuning trips the 4th-order PC-ML read
    -7.5 to -12.7 % where exact ML read -0.5 to -4.6 %, its order search still moving at p=9.
    The narrowed prior is ``m +- ZOOM_MASS m``, inside the configured mass range, and
    ``C +- ZOOM_DAMPING C``, which may reach past the configured damping range: the damping is a
    nuisance the prior only guesses (the light-truck preset's stopped at 23,000 N s/m, below its
    own 25,500, and a clipped damping pulled the mass low); the order search runs on it as on
    the first (:func:`auto_order`), is re-centred on its answer while that fits better and moved more than ``p_tolerance`` (at
    most ``ZOOM_ROUNDS`` times), and an answer is kept only when the exact model's cost there is
    lower than at the best before: the zoom cannot report an answer that fits the data worse."""
    if res is None or res.value is None:
        return res
    first_m, first_c = res.value, res.final_extras.get("damping_nspm", prior.damping_mean)
    best, best_cost = res, exact_cost(x, prior, st.order, first_m, first_c)
    m, c = first_m, first_c
    tried = []
    for _ in range(ZOOM_ROUNDS):
        narrow = _narrowed(prior, m, c)
        if narrow is None:
            break
        try:
            got = auto_order(x, narrow, st, run_on(narrow))
        except ConfigError:  # the expanded system unstable on this prior: keep what we have
            break
        if got is None or got.value is None:
            break
        c_got = got.final_extras.get("damping_nspm", narrow.damping_mean)
        cost = exact_cost(x, prior, st.order, got.value, c_got)
        tried.append((narrow, got.value, cost))
        if cost < best_cost:
            best, best_cost = got, cost
        if got is not best or abs(got.value - m) <= st.p_tolerance * abs(m):
            break  # the narrowed answer fits worse, or the centre was the answer already
        m, c = got.value, c_got
    steps = "; ".join(f"{n.mass_mean - n.mass_spread:.0f}-{n.mass_mean + n.mass_spread:.0f} kg: {v:.0f} kg "
                      f"(exact cost {cst / max(best_cost, 1e-300):.4f} of the best)" for n, v, cst in tried)
    note = (f"zoom: the first answer {first_m:.0f} kg, then on narrowed priors {steps}; kept "
            f"{best.value:.0f} kg, the best exact likelihood" if tried else "zoom: no narrowed prior to try")
    best.notes.append(note)
    c_kept = best.final_extras.get("damping_nspm")
    top = prior.damping_mean + prior.damping_spread
    if c_kept is not None and c_kept > top:
        best.notes.append(f"the damping kept ({c_kept:.0f} N s/m) lies beyond the prior's "
                          f"{prior.damping_mean - prior.damping_spread:.0f}-{top:.0f} N s/m: widen vehicle.prior")
    best.details["pc_zoom"] = {"first_kg": first_m, "values_kg": [v for _, v, _ in tried],
                               "kept_kg": best.value, "zoomed": best is not res}
    return best


def _narrowed(prior, m: float, c: float):
    """``m +- ZOOM_MASS m`` intersected with the prior's mass range and ``c +- ZOOM_DAMPING c``
    (not clipped to the prior's damping range, :func:`zoom`); ``None`` when the mass range is
    empty or no narrower."""
    lo_m = max(prior.mass_mean - prior.mass_spread, m * (1 - ZOOM_MASS))
    hi_m = min(prior.mass_mean + prior.mass_spread, m * (1 + ZOOM_MASS))
    lo_c, hi_c = c * (1 - ZOOM_DAMPING), c * (1 + ZOOM_DAMPING)
    if hi_m <= lo_m or hi_c <= lo_c or lo_m <= 0 or lo_c <= 0 or hi_m - lo_m >= 2 * prior.mass_spread * 0.999:
        return None
    return Prior((lo_m + hi_m) / 2, (hi_m - lo_m) / 2, (lo_c + hi_c) / 2, (hi_c - lo_c) / 2)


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
