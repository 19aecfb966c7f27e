"""One total-mass estimate from whatever the trip supports, with a consistency test.

Two independent measurement principles can say what a vehicle weighs: the suspension
(sprung-mass estimators on the ride model, plus the configured unsprung mass) and the
powertrain (longitudinal dynamics).  Several sprung estimators share one data set, so they are
not independent: the best-supported one represents the suspension, the hybrid or calibrated
or physical longitudinal model the powertrain.  Which is best-supported each step says by its
rank (``steps/``: 4th-order PC-ML, then 2nd-order PC-ML, exact ML, EKF, UKF, RTLS, RLS); the
``fusion`` step (``steps/fusion.py``) passes the candidates of each group in rank order.

Each method's variance is its own estimate's (a sprung estimate's already holds the spring
rate's uncertainty and the estimator's model floor measured on randomised vehicles,
``steps/sprung.py``), plus the unsprung mass's configured uncertainty (``unsprung_sd_kg``,
default 10 kg) and an extra relative sd ``sprung_model_rel_sd`` (default 5 %, below).  The two are tested for consistency,
``|m_1 - m_2| <= z sqrt(s_1^2 + s_2^2)`` with ``z`` = 2.58 (99 %); beyond it
``methods_disagree`` is flagged with both candidates.  Then, by ``combine``:

* ``select`` (the default): the better-supported method alone (the smaller std), the other a
  check.  On 30 randomised trips nothing was tuned on (``benchmarks/bench_fusion_random.py``,
  seeds 300-329) the suspension side reads low on most (mean -6 %, rms 8.5 %) while the
  powertrain's error is 4 % rms, and the inverse-variance average was further from the truth
  than the powertrain alone (4.8 % rms against 4.0 % on the 27 trips with both): averaging a biased input in moves the
  answer, whatever its weight, while the interval shrinks.  On the first half of those trips
  (the tuning half), selection was 4.03 % rms against 4.32 % for the powertrain alone and
  4.67 % for the average; on the second it equals the better input's.  With the body's pitch
  out of the IMU's grade, the dampers' split and PC-ML's zoom (later sessions, same trips)
  selection is 3.16 % rms over the 27 trips and 3.20 % on the held-out half, against the
  better input's 3.78 % and 3.27 % (the average: 3.21 % and 3.00 %).

  Checked again (2026-12-18, twelfth session) once the damping was no longer held inside the
  prior and the floors were re-measured (pc_ml_pitch 2.2 %): the first half's table gives 4.68,
  3.34, 3.19, 3.19, **2.88**, 3.16, 3.09, 3.09 %, so 5 % stays; the held-out half 3.08 % against
  the better input's 3.27 %.

  **Why ``sprung_model_rel_sd`` is 5 %** (2026-12-18, eleventh session; it was 4 %, below): the
  benchmark's datasheet now states its rates' 3 % tolerance (the 5 % default had stood in for part
  of the suspension's sd) and the model floors were measured again on the corrected simulator
  (pc_ml_pitch 3.4 %).  Chosen again on the first half from 0-10 % by the benchmark's own table
  (``bench_fusion_random.py``: fused 3.86, 3.86, 3.73, 3.78, **2.89**, 3.08, 3.08, 3.08 % for 0, 2,
  3, 4, **5**, 6, 8, 10 % against the powertrain's 4.20 %), scored on the second: 3.16 % against
  the better input's 3.27 %.  The choice is coarse: ``select`` switches whole trips, so the rms
  jumps between neighbouring values.

  How 4 % was chosen (2026-12-18, tenth session): once PC-ML pitch's own interval was
  calibrated (its model floor 4.9 % -> 0: 96-97 % coverage of the sprung mass on both
  randomised benchmarks), ``select`` preferred it on trips where its std was the smaller, yet
  the ride models read low on nearly every randomised vehicle (mean -3.9 % as a total mass;
  the independent simulator found the same sign on every trip) while the powertrain's error
  has no common sign and its interval is wide (the datasheet's 5 % torque tolerance): fused
  3.76 % rms against the powertrain's 3.78 %, and 3.37 % against 3.27 % on the held-out half.
  A bias shared by the trips is not in any one trip's interval, so the suspension input carries
  it as an extra relative sd when it is weighed against the other principle.  Chosen on the
  fusion benchmark's first half from 0, 3, 4, 4.9 and 6 % (fused 4.08, 3.96, **3.04**, 3.29,
  3.13 % against the powertrain's 4.20 %), scored on the second half: 3.24 % against the
  better input's 3.27 % (all 27 trips: 3.14 % against 3.78 %).
* ``inverse_variance``: ``m = sum(m_i / s_i^2) / sum(1 / s_i^2)``, ``s^2 = 1 / sum(1 / s_i^2)``
  when the methods agree, the better-supported one alone when they disagree (the earlier
  default; better than either input on our own simulator's fixed vehicles,
  ``bench_fusion.py``, where both inputs are unbiased).

Within the suspension group, a sprung estimate that disagrees with the median of the
others beyond ``z`` sigma (:func:`inconsistent_sprung`, with at least two others) is flagged
``inconsistent_with_others`` and passed over when the group's representative is picked: the
estimators share one data set, so one alone away from the rest has a problem of its own.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..flags import Flag

# the default candidates in rank order, for callers without a pipeline (the steps' ranks give the same)
SPRUNG_ORDER = ("pc_ml_pitch", "pc_ml", "exact_ml_pitch", "exact_ml", "ekf", "ukf", "rtls", "rls")
LONG_ORDER = ("longitudinal_hybrid", "longitudinal")


@dataclass(frozen=True)
class FusionSettings:
    sprung_model_rel_sd: float = 0.05  # the suspension input's shared bias as a total mass (module docstring)
    unsprung_sd_kg: float = 10.0
    z: float = 2.58
    combine: str = "select"  # or "inverse_variance" (the module's docstring)


def _pick(estimates: dict, order) -> tuple[str, dict] | tuple[None, None]:
    usable = [(n, estimates[n]) for n in order if estimates.get(n) and estimates[n].get("value_kg") is not None
              and estimates[n].get("std_kg") is not None]
    for name, e in usable:
        if Flag.INCONSISTENT_WITH_OTHERS.value not in e.get("flags", []):
            return name, e
    return usable[0] if usable else (None, None)


def inconsistent_sprung(estimates: dict[str, tuple[float, float]], z: float = 2.58) -> dict[str, str]:
    """``name -> note`` for each sprung estimate (``name -> (value, std)``) farther than ``z``
    sigma from the median of the others (sigma combines its std with the others' median std),
    when there are at least two others.  The median is unweighted: an overconfident outlier
    must not be the reference that the others are judged by."""
    ok = {k: v for k, v in estimates.items() if v[0] is not None and v[1] is not None and v[1] > 0}
    out = {}
    for name, (m, s) in ok.items():
        others = [(v, sd) for k, (v, sd) in ok.items() if k != name]
        if len(others) < 2:
            continue
        vals = np.array([o[0] for o in others])
        sds = np.array([o[1] for o in others])
        med = float(np.median(vals))
        zz = abs(m - med) / np.hypot(s, float(np.median(sds)))
        if zz > z:
            out[name] = (f"{m:.0f} kg is {zz:.1f} sigma from the other sprung estimators' median ({med:.0f} kg, "
                         f"{len(others)} of them): passed over by the fusion")
    return out


def fuse(estimates: dict, unsprung_kg: float, fs: FusionSettings = FusionSettings(),
         sprung_order=SPRUNG_ORDER, long_order=LONG_ORDER) -> dict:
    """The ``mass`` section of summary.json from its ``estimates`` (key -> summary dict);
    ``sprung_order``, ``long_order``: the candidate keys of each group, best first."""
    methods = []
    name, e = _pick(estimates, sprung_order)
    if name:
        sd = float(np.sqrt(e["std_kg"] ** 2 + (fs.sprung_model_rel_sd * e["value_kg"]) ** 2 + fs.unsprung_sd_kg ** 2))
        methods.append({"method": "suspension", "estimator": name, "total_kg": e["value_kg"] + unsprung_kg,
                        "std_kg": sd, "note": f"{name} sprung mass + {unsprung_kg:g} kg configured unsprung mass"})
    name, e = _pick(estimates, long_order)
    if name:
        methods.append({"method": "longitudinal", "estimator": name, "total_kg": e["value_kg"], "std_kg": e["std_kg"],
                        "note": f"{name} (longitudinal dynamics)"})
    out = {"total_kg": None, "std_kg": None, "interval_95_kg": None, "method": "none", "methods": methods,
           "consistency": None, "flags": []}
    if not methods:
        out["method"] = "none: no estimator produced a value"
        out["flags"].append(Flag.NO_ESTIMATE.value)
        return out
    if len(methods) == 1:
        m = methods[0]
        out.update(total_kg=m["total_kg"], std_kg=m["std_kg"], method=m["note"])
    else:
        (a, b) = methods
        diff = a["total_kg"] - b["total_kg"]
        z = abs(diff) / np.sqrt(a["std_kg"] ** 2 + b["std_kg"] ** 2)
        out["consistency"] = {"difference_kg": float(diff), "z": float(z), "limit_z": fs.z}
        best, other = sorted((a, b), key=lambda m: m["std_kg"])
        if z > fs.z:
            out["flags"].append(Flag.METHODS_DISAGREE.value)
            out.update(total_kg=best["total_kg"], std_kg=best["std_kg"],
                       method=f"{best['note']} alone: {a['estimator']} ({a['total_kg']:.0f} kg) and {b['estimator']} "
                              f"({b['total_kg']:.0f} kg) disagree by {z:.1f} sigma, so not averaged; "
                              f"{best['estimator']} has the smaller std")
        elif fs.combine == "select":
            out.update(total_kg=best["total_kg"], std_kg=best["std_kg"],
                       method=f"{best['note']}, the better-supported method (the smaller std); the {other['method']}'s "
                              f"{other['total_kg']:.0f} kg ({other['estimator']}) agrees within {z:.1f} sigma")
        else:
            w = np.array([1 / a["std_kg"] ** 2, 1 / b["std_kg"] ** 2])
            vals = np.array([a["total_kg"], b["total_kg"]])
            out.update(total_kg=float(w @ vals / w.sum()), std_kg=float(np.sqrt(1 / w.sum())),
                       method=f"fusion of {a['estimator']} and {b['estimator']} (inverse-variance weights)")
    out["interval_95_kg"] = [out["total_kg"] - 1.96 * out["std_kg"], out["total_kg"] + 1.96 * out["std_kg"]]
    return out
