"""``pc_ml``: polynomial-chaos maximum likelihood (Pence et al., section 3;
``estimators/pc_ml.py``), at a fixed truncation order ``p`` with a ``p + 2`` check, or raising
``p`` (3, 5, 7, 9) until the estimate stops moving (the paper's advice).

    - pc_ml: {order: 4, p: auto, p_tolerance: 0.01}
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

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
        history, res = [], None
        for p in AUTO_ORDERS:
            nxt = run(p)
            if nxt.value is None:
                return nxt if res is None else res
            history.append((p, nxt.value))
            done = res is not None and abs(nxt.value - res.value) <= st.p_tolerance * abs(res.value)
            res = nxt
            if done:
                break
        steps = ", ".join(f"p={p}: {v:.0f} kg" for p, v in history)
        moved = (history[-1][1] - history[-2][1]) / history[-2][1] if len(history) > 1 else 0.0
        note = f"truncation order auto: {steps}"
        if abs(moved) <= st.p_tolerance:
            res.notes.append(note)
        else:
            res.flag(Flag.TRUNCATION_UNRESOLVED, note + f" - still moving at p={AUTO_ORDERS[-1]}")
        res.final_extras["pc_order"] = float(history[-1][0])
        res.final_extras["pc_order_check_pct"] = 100 * moved
        return res
