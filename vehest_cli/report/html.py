"""``report.html``: one self-contained page per trip (no network resources), written by
``vehest estimate`` and rebuilt from an output folder by ``vehest report OUTDIR``.  Its plots
are interactive by default (``report/interactive.py``: Bokeh, inlined, linked time axes), or
matplotlib PNGs embedded as data (``outputs.report: static``, ``vehest report --static``).

The page is rendered by jinja2 from ``templates/report.html.j2`` with autoescaping on, so
every string from a log, a DBC, a config or summary.json (channel, message and topic names,
estimator keys, methods, labels, warnings) is escaped by the engine; nothing is pasted in
with f-strings.  A Content-Security-Policy meta tag forbids every script but the page's own
inline ones (by their sha256: on an interactive page BokehJS and a fixed boot script too; the
data are JSON blocks, never executed), every style but the page's own (interactive: inline
styles, which BokehJS sets from script), and every load but ``data:`` images.  summary.json
is validated against its JSON Schema (``summary.schema.json``) before anything is read from
it; the simulator's truth is read only from ``truth.json`` in the output folder (copied there
by ``vehest estimate`` from beside the log), never from a path stored in the summary.

Sections (element ids): ``overview`` (duration, distance, speed), ``mass`` (the fused total,
each method, the consistency test), ``estimators`` (each trace with its 95 % band, +-10 %
around the fused value, the truth when a simulator's ``truth.json`` is beside the log),
``terrain`` (labels along distance, impulses marked, against the simulator's terrain when its
truth.json has it), ``longitudinal`` (what the selection removed and kept, rules in words),
``quality`` (channel rates, gaps, saturation, clock), ``warnings``, ``settings`` (version,
config, the steps that ran).  The headline says its interval is a 95 % one and the tables' a
standard deviation; ``why`` says what the total rests on, whether the estimators agree and
every flag in words.
"""

from __future__ import annotations

import base64
import csv
import hashlib
import io
import json
import math
from pathlib import Path

import numpy as np

from ..errors import LogFormatError
from ..io.tripfile import atomic_write_bytes
from ..smallfiles import read_regular

RULE_WORDS = {"missing_data": "a channel missing", "speed": "too slow or too fast", "acceleration": "hard acceleration",
              "braking": "braking", "clutch_or_shift": "clutch open or shifting", "not_straight": "turning",
              "grade_unstable": "grade changing too fast", "low_torque": "too little drive torque"}

TERRAIN_COLOURS = {"smooth_asphalt": "#4c72b0", "rough_asphalt": "#55a868", "gravel": "#c44e52", "brick": "#8172b2",
                   "dirt_road": "#ccb974", "unknown": "#bbbbbb"}


class ReportInputError(LogFormatError):
    """An output folder file the report cannot read (names the file and line)."""


def read_csv(path: Path, numeric: tuple[str, ...], required: bool = True, max_rows: int = 10_000_000
             ) -> list[dict] | None:
    """Rows of a CSV with the ``numeric`` columns parsed (empty cells -> NaN); errors name the
    file and line; more than ``max_rows`` rows is an error."""
    if not path.exists():
        if required:
            raise ReportInputError(f"{path}: not found (is this a vehest output folder?)")
        return None
    rows = []
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        missing = [c for c in numeric if c not in (reader.fieldnames or [])]
        if missing:
            raise ReportInputError(f"{path} line 1: missing column(s) {', '.join(missing)}")
        for i, r in enumerate(reader, start=2):
            if i - 1 > max_rows:
                raise ReportInputError(f"{path} line {i}: more than {max_rows} rows (vehest writes fewer)")
            if None in r or any(v is None for v in r.values()):
                raise ReportInputError(f"{path} line {i}: wrong number of fields")
            for c in numeric:
                v = r[c]
                try:
                    r[c] = float(v) if v != "" else float("nan")
                except ValueError:
                    raise ReportInputError(f"{path} line {i}: {c} = {v!r} is not a number") from None
            rows.append(r)
    return rows


def _png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=96, bbox_inches="tight")
    import matplotlib.pyplot as plt

    plt.close(fig)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def _fig(h: float = 2.8):
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(12.5, h))
    ax.grid(alpha=0.3)
    return fig, ax


def _overview(summ: dict, over: list[dict] | None, static: bool = True) -> dict:
    tr = summ["trip"]
    dist = f"{tr['distance_m'] / 1000:.2f} km" if tr.get("distance_m") else "no speed channel"
    rows = [("source", tr.get("source")), ("start (UTC)", tr.get("start") or "not in the log (times are since its start)"),
            ("duration", f"{tr['duration_s']:.0f} s"),
            ("distance", dist), ("sha256", (tr.get("sha256") or "")[:16] + "...")]
    out = {"rows": [(k, "" if v is None else str(v)) for k, v in rows], "img": None}
    if static and over and "speed_mps" in over[0]:
        fig, ax = _fig(2.2)
        ax.plot([r["t"] for r in over], [3.6 * r["speed_mps"] for r in over], lw=1)
        ax.set_xlabel("time [s]")
        ax.set_ylabel("speed [km/h]")
        out["img"] = _png(fig)
    return out


def _mass(summ: dict) -> dict:
    m = summ["mass"]
    out = {"total_kg": None, "method": m.get("method", "").removeprefix("none: "), "flags": list(m.get("flags", [])),
           "methods": [{"method": x["method"], "estimator": x["estimator"], "total_kg": _kg(x["total_kg"]),
                        "std_kg": _kg(x["std_kg"])} for x in m.get("methods", [])], "consistency": None}
    if m.get("total_kg") is not None:
        lo, hi = m["interval_95_kg"]
        out.update(total_kg=_kg(m["total_kg"]), half_width_kg=_kg(1.96 * m["std_kg"]), lo_kg=_kg(lo), hi_kg=_kg(hi))
    c = m.get("consistency")
    if c:
        out["consistency"] = {"difference_kg": _kg(c["difference_kg"]), "z": _f(c["z"], 1), "limit_z": f"{c['limit_z']:g}"}
    segs = (summ.get("mass_segments") or {}).get("segments") or []
    out["segments"] = [{"start": _f(x["start_s"], 0), "end": _f(x["end_s"], 0), "value_kg": _kg(x["value_kg"]),
                        "interval": "-" if not x.get("interval_95_kg") else
                        f"{_kg(x['interval_95_kg'][0])}-{_kg(x['interval_95_kg'][1])}",
                        "change_kg": "-" if x.get("change_kg") is None else f"{x['change_kg']:+.0f}",
                        "z": _f(x.get("change_z"), 1), "changed": "yes" if x.get("payload_change") else ""}
                       for x in segs]
    r = summ.get("reported_weight")
    out["reported"] = None
    if r:
        out["reported"] = {"value_kg": _kg(r["value_kg"]), "min_kg": _kg(r["min_kg"]), "max_kg": _kg(r["max_kg"]),
                           "difference_kg": _kg(r["difference_kg"]) if r["difference_kg"] is not None else None,
                           "difference_pct": _f(r["difference_pct"], 1) if r["difference_pct"] is not None else None}
    return out


def _estimators(summ: dict, traces: list[dict], truth: dict | None, static: bool = True) -> dict:
    est = summ["estimates"]
    rows = [{"name": k, "quantity": e["quantity"], "value_kg": _kg(e["value_kg"]), "std_kg": _kg(e["std_kg"]),
             "converged": "yes" if e["converged"] else "no", "flags": "; ".join(e.get("flags", []))}
            for k, e in est.items()]
    imgs = []
    fused = summ["mass"].get("total_kg")
    unsprung = next((x["total_kg"] - est[x["estimator"]]["value_kg"] for x in summ["mass"].get("methods", [])
                     if x["method"] == "suspension" and x["estimator"] in est
                     and est[x["estimator"]]["value_kg"] is not None and x["total_kg"] is not None), None)
    for quantity, title in (("sprung_mass", "sprung mass"), ("total_mass", "total mass")):
        names = [k for k, e in est.items() if e["quantity"] == quantity]
        if not names or not static:
            continue
        fig, ax = _fig(3.2)
        for k in names:
            rs = [r for r in traces if r["estimator"] == k]
            if not rs:
                continue
            t = np.array([r["t"] for r in rs])
            v = np.array([r["value"] for r in rs])
            s = np.array([r["std"] for r in rs])
            line, = ax.plot(t, v, lw=1.2, label=k)
            ax.fill_between(t, v - 1.96 * s, v + 1.96 * s, color=line.get_color(), alpha=0.15, lw=0)
        ref = fused if quantity == "total_mass" else (fused - unsprung if fused is not None and unsprung is not None
                                                      else None)
        if ref is not None:  # the fused total, as a sprung mass on the sprung plot (minus the unsprung mass)
            what = "the fused total" if quantity == "total_mass" else "the fused total's sprung part"
            ax.axhspan(0.9 * ref, 1.1 * ref, color="0.85", alpha=0.5, label=f"+-10 % of {what} ({ref:.0f} kg)",
                       zorder=0)
        tv = (truth or {}).get("sprung_kg" if quantity == "sprung_mass" else "total_kg")
        if tv is not None:
            ax.axhline(tv, color="k", ls="--", lw=1, label=f"truth {tv:.0f} kg")
        ax.set_xlabel("time [s]")
        ax.set_ylabel(f"{title} [kg]")
        ax.set_title(f"{title}: each line an estimator, its shaded band the 95 % interval", fontsize=11)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=10, ncol=3, loc="lower right", framealpha=0.9)
        imgs.append({"src": _png(fig), "alt": f"{title} estimates over time"})
    return {"rows": rows, "imgs": imgs}


def _terrain(summ: dict, rows: list[dict] | None, impulses: list[dict] | None, truth_rows: list[dict] | None,
             static: bool = True) -> dict | None:
    ter = summ.get("terrain")
    if not ter or rows is None:
        return None
    out = {"segments": ter["segments"], "impulses": ter["impulses"],
           "fractions": ", ".join(f"{k} {100 * v:.0f} %" for k, v in ter["fractions"].items()), "img": None,
           "agreement": _terrain_agreement(rows, truth_rows) if truth_rows else None,
           "impulse_rows": [{"t": _f(i["t_start"], 1), "x": _f(i["x_start_m"], 1),
                             "ptp_mm": _kg(1000 * i["peak_to_peak_m"]), "ratio": _f(i["ratio"], 1)}
                            for i in impulses or []]}
    if static:
        out["img"] = _terrain_png(rows, impulses, truth_rows)
    return out


def _terrain_png(rows: list[dict], impulses: list[dict] | None, truth_rows: list[dict] | None) -> str:
    fig, ax = _fig(2.6 if truth_rows else 1.9)
    seen = set()
    y0, h = (0.5, 0.5) if truth_rows else (0.0, 1.0)
    for r in rows:
        c = TERRAIN_COLOURS.get(r["label"], "#444444")
        ax.axvspan(r["x_start_m"], r["x_end_m"], ymin=y0, ymax=y0 + h, color=c, lw=0,
                   label=None if r["label"] in seen else r["label"])
        seen.add(r["label"])
    if truth_rows:
        for r in truth_rows:
            c = TERRAIN_COLOURS.get(r["label"], "#444444")
            ax.axvspan(r["x_start_m"], r["x_end_m"], ymin=0.0, ymax=0.45, color=c, lw=0,
                       label=None if r["label"] in seen else r["label"])
            seen.add(r["label"])
        ax.set_yticks([0.22, 0.75], ["truth", "vehest"])
    else:
        ax.set_yticks([])
    for i in impulses or []:
        ax.axvline(i["x_start_m"], color="#d62728", lw=2.2, ymin=y0, ymax=1.0)
    ax.set_xlabel("distance [m]  (red lines: impulses: potholes, bumps, crossings)")
    ax.legend(fontsize=10, ncol=1, loc="upper left", bbox_to_anchor=(1.005, 1.0), framealpha=0.9)
    return _png(fig)


def _spectra_png(spectra: dict | None) -> str | None:
    if not spectra or "f_hz" not in spectra:
        return None
    fig, ax = _fig(3.0)
    f = spectra["f_hz"]
    for k, p in spectra.items():
        if k.endswith("_psd"):
            ok = (f > 0) & np.isfinite(p) & (p > 0)
            ax.loglog(f[ok], p[ok], lw=1, label=k.removesuffix("_psd"))
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("PSD [(m/s^2)^2/Hz]")
    ax.legend(fontsize=10, loc="lower left")
    return _png(fig)


def _terrain_agreement(rows: list[dict], truth_rows: list[dict]) -> dict:
    """Segments whose labelled stretch of the simulator's truth holds them whole: correct,
    unknown, wrong (the paper's table)."""
    n = ok = unk = 0
    for r in rows:
        lab = next((t["label"] for t in truth_rows if t["x_start_m"] <= r["x_start_m"] and r["x_end_m"] <= t["x_end_m"]),
                   None)
        if lab is None or r.get("reason") in ("gap", "speed"):
            continue
        n += 1
        unk += r["label"] == "unknown"
        ok += r["label"] == lab
    pct = (lambda k: f"{100 * k / n:.0f}") if n else (lambda k: "-")
    return {"segments": n, "correct": pct(ok), "unknown": pct(unk), "wrong": pct(n - ok - unk)}


def _why(summ: dict) -> list[str]:
    """The "why this estimate" box: which estimates the total rests on, whether the estimators
    agree, and every flag in words."""
    from ..flags import describe as words

    m, est = summ["mass"], summ["estimates"]
    out = []
    used = [x for x in m.get("methods", []) if x.get("total_kg") is not None]
    if m.get("total_kg") is None:
        out.append(f"No total mass: {m.get('method', '').removeprefix('none: ')}.")
    elif used:
        out.append(("The candidates: " if len(used) > 1 else "The total rests on ") + " and ".join(
            f"{x['method']} ({x['estimator']}: {x['total_kg']:.0f} +- {1.96 * x['std_kg']:.0f} kg)" for x in used)
            + f"; {m.get('method')}.")
    sprung = {k: e for k, e in est.items() if e["quantity"] == "sprung_mass" and e["value_kg"] is not None}
    pick = next((x["estimator"] for x in used if x["method"] == "suspension"), None)
    if pick:
        passed = [k for k, e in sprung.items() if "inconsistent_with_others" in e.get("flags", [])]
        why = ("the first usable one in the fusion's order (the model with the body's pitch first, then the "
               "polynomial-chaos and exact likelihoods, then the recursive and Kalman filters)")
        out.append(f"{pick} speaks for the suspension: {why}"
                   + (f"; passed over as inconsistent with the others: {', '.join(passed)}" if passed else "") + ".")
    if len(sprung) >= 2:
        vals = [e["value_kg"] for e in sprung.values()]
        named = [(k, e["value_kg"], e["std_kg"]) for k, e in sprung.items() if e["std_kg"] is not None]
        apart = [f"{a} and {b} ({abs(va - vb):.0f} kg apart)" for i, (a, va, sa) in enumerate(named)
                 for b, vb, sb in named[i + 1:] if abs(va - vb) > 1.96 * math.hypot(sa, sb)]
        text = f"The {len(sprung)} sprung estimators give {min(vals):.0f}-{max(vals):.0f} kg"
        if named:
            text += f" with 95 % half-widths of {1.96 * min(x[2] for x in named):.0f}-{1.96 * max(x[2] for x in named):.0f} kg"
        out.append(text + (": every pair agrees within its combined 95 % interval." if not apart else
                           f"; they disagree beyond their intervals: {'; '.join(apart)}. Read the total's interval "
                           "with care: one of the models does not fit this vehicle."))
    for k, e in est.items():
        for f in e.get("flags", []):
            out.append(f"{k}: {words(f)}.")
    for f in m.get("flags", []):
        out.append(f"total: {words(f)}.")
    return out


def _settings(summ: dict) -> dict:
    """The collapsible "version, config and pipeline" section."""
    cfg = summ.get("config") or {}
    return {"version": cfg.get("vehest_version") or "(not recorded)", "schema": summ.get("schema", ""),
            "config_path": cfg.get("path") or "(none)", "found_by": cfg.get("found_by") or "",
            "pipeline": list(cfg.get("pipeline") or [])}


def _longitudinal(summ: dict, over: list[dict] | None, static: bool = True) -> dict | None:
    for k, e in summ["estimates"].items():
        sel = e.get("selection")
        if not sel:
            continue
        names = list(sel["removed_fraction"])
        rules = [{"rule": n, "words": RULE_WORDS.get(n, n), "pct": _f(100 * sel["removed_fraction"][n], 1)}
                 for n in names]
        out = {"name": k, "kept_s": _kg(sel["kept_s"]), "kept_pct": _kg(100 * sel["kept_fraction"]), "imgs": [],
               "rules": rules}
        if not static:
            return out
        fig, ax = _fig(2.2)
        ax.barh([RULE_WORDS.get(n, n) for n in names], [100 * sel["removed_fraction"][n] for n in names],
                color="#c44e52")
        ax.set_xlabel("share of the trip the rule removes [%] (rules overlap)")
        imgs = [{"src": _png(fig), "alt": f"{k} selection rules"}]
        col = f"{k}_selected"
        if over and col in over[0]:
            fig, ax = _fig(1.6)
            ax.fill_between([r["t"] for r in over], [r[col] for r in over], step="mid", color="#55a868", lw=0)
            ax.set_ylim(0, 1.05)
            ax.set_ylabel("selected")
            ax.set_xlabel("time [s]")
            imgs.append({"src": _png(fig), "alt": f"{k} selected samples over time"})
        out["imgs"] = imgs
        return out
    return None  # one selection is shown (the models share it)


def _quality(summ: dict) -> dict:
    q = summ.get("data_quality") or {}
    chans = [{"name": n, "rate_hz": _f(c.get("rate_hz"), 1), "gaps": c.get("gaps") or 0,
              "longest_gap_s": _f(c.get("longest_gap_s"), 3), "out_of_order": c.get("out_of_order") or 0,
              "saturated_pct": _f(None if c.get("saturated_fraction") is None else 100 * c["saturated_fraction"], 2)}
             for n, c in (q.get("channels") or {}).items()]
    return {"issues": list(q.get("issues", [])), "channels": chans}


def _kg(v) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:.0f}"


def _f(v, d: int) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:.{d}f}"


CSS = """body{font-family:sans-serif;max-width:1300px;margin:1em auto;color:#222}.why{background:#f4f6fa;
border:1px solid #c8d0e0;padding:.3em .8em;margin:.6em 0}.why ul{margin:.2em 0}h1{font-size:1.4em}
h2{font-size:1.15em;border-bottom:1px solid #ccc;margin-top:1.5em}table{border-collapse:collapse;margin:.5em 0;
font-size:.85em}td,th{border:1px solid #ccc;padding:2px 6px;text-align:left}img{max-width:100%;display:block}
.big{font-size:1.5em;font-weight:bold}.bad{color:#a00;font-weight:bold}.flag{background:#fdd;padding:1px 6px;
margin-right:4px;border-radius:3px}@media print{section{page-break-inside:avoid}}"""

# marks the page once its images have loaded (the browser test reads it); the one script
SCRIPT = """window.addEventListener('load',function(){var ok=Array.prototype.every.call(document.images,
function(i){return i.complete&&i.naturalWidth>0});document.body.setAttribute('data-images-ok',ok?'yes':'no');
document.body.setAttribute('data-images',document.images.length);});"""


def _sha(text: str) -> str:
    return "'sha256-" + base64.b64encode(hashlib.sha256(text.encode()).digest()).decode() + "'"


# nothing but the page's own style and script (by hash) and inline images; no fetch, frame,
# form, base or plugin
CSP = (f"default-src 'none'; img-src data:; style-src {_sha(CSS)}; script-src {_sha(SCRIPT)}; "
       "base-uri 'none'; form-action 'none'; object-src 'none'")

SUMMARY_LIMIT = 64 << 20
SIGNAL_ROWS = 20_000  # signals.csv has at most timeline.MAX_BINS rows, spectra.csv 2049
OVERVIEW_ROWS = 2_000_000  # 1 Hz: 23 days of log
TRUTH_LIMIT = 1 << 20


def _environment():
    import jinja2

    return jinja2.Environment(loader=jinja2.PackageLoader("vehest_cli.report", "templates"),
                              autoescape=True, undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True)


def _bounded_text(path: Path, limit: int) -> str:
    """A regular file's text, refusing links to devices, special files and sizes over ``limit``."""
    data = read_regular(path, limit, ReportInputError, "output")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ReportInputError(f"{path}: not UTF-8 text (byte {exc.start})") from None


def summary_schema() -> dict:
    return json.loads((Path(__file__).parent / "summary.schema.json").read_text())


def read_summary(sp: Path) -> dict:
    """summary.json, parsed and validated against its JSON Schema (errors name the field)."""
    import jsonschema

    if not sp.exists():
        raise ReportInputError(f"{sp}: not found (is this a vehest output folder?)")
    try:
        summ = json.loads(_bounded_text(sp, SUMMARY_LIMIT))
    except json.JSONDecodeError as exc:
        raise ReportInputError(f"{sp} line {exc.lineno}: not valid JSON ({exc.msg})") from None
    schema = summary_schema()
    err = jsonschema.exceptions.best_match(jsonschema.validators.validator_for(schema)(schema).iter_errors(summ))
    if err is not None:
        where = "/".join(str(p) for p in err.absolute_path) or "(the top level)"
        msg = err.message if len(err.message) <= 160 else err.message[:157] + "..."
        raise ReportInputError(f"{sp}: {where}: {msg} (not a summary this vehest wrote: rerun vehest estimate)")
    return summ


def read_truth(out_dir: Path) -> dict | None:
    """``OUTDIR/truth.json`` (the simulator's masses, copied by ``vehest estimate``), or None."""
    tp = Path(out_dir) / "truth.json"
    return read_truth_file(tp) if tp.exists() else None


def read_truth_terrain(out_dir: Path) -> list[dict] | None:
    """The simulator's terrain stretches of ``OUTDIR/truth.json``, or None."""
    return truth_terrain_file(Path(out_dir) / "truth.json")


def truth_terrain_file(tp: Path) -> list[dict] | None:
    """A simulator truth file's terrain stretches (``terrain_segments``): label and distances,
    numbers and short labels only (at most 10 000); None when there are none or they are not
    that shape."""
    if not tp.exists():
        return None
    try:
        segs = json.loads(_bounded_text(tp, TRUTH_LIMIT)).get("terrain_segments")
    except (json.JSONDecodeError, AttributeError):
        return None
    if not isinstance(segs, list):
        return None
    out = []
    for s_ in segs[:10_000]:
        if not isinstance(s_, dict):
            return None
        a, b, lab = s_.get("x_start_m"), s_.get("x_end_m"), s_.get("label")
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in (a, b)) \
                or not isinstance(lab, str):
            return None
        out.append({"x_start_m": float(a), "x_end_m": float(b), "label": lab[:64]})
    return out or None


def read_truth_file(tp: Path) -> dict:
    """The masses of a simulator's truth file (bounded, numbers only)."""
    try:
        masses = json.loads(_bounded_text(tp, TRUTH_LIMIT)).get("masses")
    except (json.JSONDecodeError, AttributeError):
        raise ReportInputError(f"{tp}: not a JSON object with 'masses'") from None
    return truth_masses(masses, tp)


def truth_masses(masses, where) -> dict:
    """The numeric masses of a simulator's truth file (``sprung_kg``, ``total_kg``)."""
    if not isinstance(masses, dict):
        raise ReportInputError(f"{where}: 'masses' is not an object")
    out = {}
    for k in ("sprung_kg", "total_kg"):
        v = masses.get(k)
        if v is not None:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ReportInputError(f"{where}: masses.{k} = {str(v)[:40]!r} is not a number")
            out[k] = float(v)
    return out


def read_columns(path: Path, max_rows: int = 100_000, max_cols: int = 400) -> dict[str, np.ndarray] | None:
    """A numeric CSV vehest wrote (``overview.csv``, ``signals.csv``, ``spectra.csv``) as
    columns; ``None`` when absent.  Bounded: more columns or rows than vehest writes is an
    error naming the file (a hostile or foreign file is not plotted)."""
    if not path.exists():
        return None
    with open(path, newline="") as fh:
        cols = next(csv.reader(fh), [])
    if len(cols) > max_cols:
        raise ReportInputError(f"{path} line 1: {len(cols)} columns, more than the {max_cols} vehest writes")
    if path.stat().st_size > 32 * max_rows * max(len(cols), 1):  # 32 bytes a cell is more than vehest writes
        raise ReportInputError(f"{path}: {path.stat().st_size / 1e6:.0f} MB, more than the {max_rows} rows "
                               "vehest writes")
    fast = _arrow_columns(path, cols)  # pyarrow's C reader, 10x the csv module's speed
    if fast is not None and len(next(iter(fast.values()), ())) <= max_rows:
        return fast
    rows = read_csv(path, tuple(cols), max_rows=max_rows)  # the slow path names the bad line
    return {c: np.array([r[c] for r in rows], float) for c in cols}


def _arrow_columns(path: Path, cols: list[str]) -> dict[str, np.ndarray] | None:
    """The columns as float64 (empty cells NaN), or ``None`` if pyarrow finds anything but
    numbers in the header's columns (``read_columns`` then reads it again to say where)."""
    import pyarrow as pa
    import pyarrow.csv as pcsv

    if len(set(cols)) != len(cols):
        return None
    try:
        table = pcsv.read_csv(path, convert_options=pcsv.ConvertOptions(
            column_types={c: pa.float64() for c in cols}, strings_can_be_null=True))
    except (pa.ArrowInvalid, pa.ArrowTypeError, OSError, ValueError):
        return None
    if table.column_names != cols:
        return None
    return {c: table.column(c).to_numpy(zero_copy_only=False).astype(float) for c in cols}


def _rows(cols: dict | None) -> list[dict] | None:
    if cols is None:
        return None
    names = list(cols)
    return [dict(zip(names, vals)) for vals in zip(*(cols[n].tolist() for n in names))]


def render(out_dir: Path, summ: dict | None = None, static: bool = False) -> str:
    """The page for ``out_dir``; ``summ``: the summary (``vehest estimate``, before writing
    it), else ``out_dir/summary.json`` read and validated (``vehest report``).  ``static``:
    matplotlib PNGs instead of the interactive Bokeh plots (``report/interactive.py``)."""
    out_dir = Path(out_dir)
    if summ is None:
        summ = read_summary(out_dir / "summary.json")
    traces = read_csv(out_dir / "traces.csv", ("t", "value", "std"))
    terrain = read_csv(out_dir / "terrain.csv", ("t_start", "t_end", "x_start_m", "x_end_m"), required=False)
    impulses = read_csv(out_dir / "impulses.csv", ("t_start", "t_end", "x_start_m", "x_end_m", "peak_to_peak_m", "ratio"),
                        required=False)
    over_cols = read_columns(out_dir / "overview.csv", max_rows=OVERVIEW_ROWS)
    over = _rows(over_cols)
    truth = read_truth(out_dir)
    truth_terrain = read_truth_terrain(out_dir)
    page = _environment().get_template("report.html.j2")
    from markupsafe import Markup

    plots = None
    csp, scripts = CSP, [SCRIPT]
    if not static:
        from . import interactive

        signals = read_columns(out_dir / "signals.csv", max_rows=SIGNAL_ROWS)
        spectra = read_columns(out_dir / "spectra.csv", max_rows=SIGNAL_ROWS)
        plots = interactive.build(summ, traces, terrain, impulses, over_cols, signals, spectra, truth, truth_terrain,
                                  TERRAIN_COLOURS)
        if plots["roots"]:
            scripts = [SCRIPT, interactive.bokeh_js(), interactive.BOOT]
            csp = interactive_csp(scripts)
            plots["bokeh"] = Markup(scripts[1])
            plots["boot"] = Markup(interactive.BOOT)
            plots["docs"] = Markup(plots["docs"])
            plots["render_items"] = Markup(plots["render_items"])
        else:
            plots = None
    return page.render(
        title=Path(summ["trip"].get("source") or "trip").name, csp=csp, css=Markup(CSS), script=Markup(SCRIPT),
        overview=_overview(summ, over, static), mass=_mass(summ), truth=truth,
        estimators=_estimators(summ, traces, truth, static),
        terrain=_terrain(summ, terrain, impulses, truth_terrain, static), longitudinal=_longitudinal(summ, over, static),
        quality=_quality(summ), why=_why(summ), settings=_settings(summ), rule_words=RULE_WORDS, plots=plots,
        spectra_img=_spectra_png(read_columns(out_dir / "spectra.csv", max_rows=SIGNAL_ROWS)) if static else None,
        warnings=list(summ.get("warnings", [])), schema=summ["schema"])


def interactive_csp(scripts: list[str]) -> str:
    """The interactive page's policy: scripts only the page's own, by hash (BokehJS and its
    boot script among them; no eval); styles inline, because BokehJS styles its elements from
    script (a stylesheet cannot run code, and with every load but ``data:`` images refused it
    cannot send anything anywhere)."""
    return (f"default-src 'none'; img-src data:; style-src 'unsafe-inline'; "
            f"script-src {' '.join(_sha(s) for s in scripts)}; "
            "base-uri 'none'; form-action 'none'; object-src 'none'")


def write_report(out_dir: Path, summ: dict | None = None, static: bool = False) -> Path:
    text = render(out_dir, summ, static)
    path = Path(out_dir) / "report.html"
    atomic_write_bytes(path, lambda tmp: Path(tmp).write_text(text, encoding="utf-8"))
    return path
