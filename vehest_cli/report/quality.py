"""The data-quality panel's facts, from a trip table and its ingest metadata: per channel the
source rate, gaps, out-of-order and duplicate timestamps, and saturation (the share of samples
sitting on the channel's extreme value in runs, as a clipped sensor or a full-scale CAN signal
does); plus the reader's truncation."""

from __future__ import annotations

import numpy as np

from ..dsp.runs import true_runs


def saturated_fraction(x: np.ndarray, min_run: int = 5, grid_per_source: float = 1.0, min_runs: int = 3) -> float:
    """Share of samples equal to the column's max or min in runs of at least ``min_run``
    *source* samples (a grid sample stands for ``1 / grid_per_source`` of them: a 10 Hz signal
    on a 100 Hz grid repeats each value ten times), counted only when the extreme is held in at
    least ``min_runs`` separate runs: a clipped sensor or a full-scale signal meets its limit
    again and again, while a trip's one highest peak, held a few samples by a quantised signal,
    is not full scale (a false positive on a real RAV4's yaw_rate)."""
    x = np.asarray(x, float)
    ok = np.isfinite(x)
    if ok.sum() < 10:
        return 0.0
    hi, lo = np.nanmax(x), np.nanmin(x)
    if hi == lo:
        return 0.0
    need = min_run * max(grid_per_source, 1.0)
    total = 0
    for v in (hi, lo):
        at = ok & (x == v)
        r = true_runs(at)
        runs = r[:, 1] - r[:, 0]
        long = runs[runs >= need]
        if long.size >= min_runs:
            total += int(long.sum())
    return float(total / ok.sum())


def data_quality(cols: dict, meta: dict) -> dict:
    chans = {}
    for name, st in (meta.get("channels") or {}).items():
        if name not in cols:
            continue
        # saturation only where a flat top is implausible (accelerometers, rates): a speed held at
        # the trip's maximum or a pedal switch is not a clipped sensor
        grid = meta.get("rate_hz") or 0.0
        per = grid / st["rate_hz"] if grid and st.get("rate_hz") else 1.0
        sat = saturated_fraction(cols[name], grid_per_source=per) \
            if name.startswith("accel_") or name.endswith("_rate") else None
        chans[name] = {"rate_hz": st.get("rate_hz"), "samples": st.get("samples"), "gaps": st.get("gaps"),
                       "longest_gap_s": st.get("longest_gap_s"), "out_of_order": st.get("sorted"),
                       "duplicates": st.get("duplicates"), "saturated_fraction": sat}
    reader = meta.get("reader") or {}
    issues = [f"{n}: {100 * c['saturated_fraction']:.1f} % of samples at full scale" for n, c in chans.items()
              if (c["saturated_fraction"] or 0) > 0.001]
    issues += [f"{n}: {c['gaps']} gaps (longest {c['longest_gap_s']:.2f} s)" for n, c in chans.items()
               if c.get("gaps")]
    issues += [f"{n}: {c['out_of_order']} out-of-order timestamps (clock jumps) sorted" for n, c in chans.items()
               if c.get("out_of_order")]
    if reader.get("truncated"):
        issues.append("the log is truncated; reading stopped early")
    return {"channels": chans, "truncated": bool(reader.get("truncated")), "data_frames": reader.get("data_frames"),
            "error_frames": reader.get("error_frames"), "issues": issues}


def overview(cols: dict, step_s: float = 1.0) -> dict[str, np.ndarray]:
    """1 Hz trip overview for the report: time, speed, distance."""
    t = np.asarray(cols["t"], float)
    if t.size < 2:
        return {"t": t}
    dt = t[1] - t[0]
    k = max(1, int(round(step_s / dt)))
    out = {"t": t[::k]}
    if "speed" in cols:
        v = np.asarray(cols["speed"], float)
        out["speed_mps"] = v[::k]
        out["distance_m"] = (np.cumsum(np.nan_to_num(v)) * dt)[::k]
    return out
