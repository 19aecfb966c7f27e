"""``report.html``: one self-contained page per trip (plots embedded as PNG data, no network
resources), written by ``vehest estimate`` and rebuilt from an output folder by
``vehest report OUTDIR``.

Sections (element ids): ``overview`` (duration, distance, speed), ``mass`` (the fused total,
each method, the consistency test), ``estimators`` (each trace with its 95 % band, +-10 %
around the fused value, the truth when a simulator's ``truth.json`` is beside the log),
``terrain`` (labels along distance, impulses marked), ``longitudinal`` (what the selection
removed and kept), ``quality`` (channel rates, gaps, saturation, clock), ``warnings``.
"""

from __future__ import annotations

import base64
import csv
import html
import io
import json
from pathlib import Path

import numpy as np

from ..errors import LogFormatError
from ..io.tripfile import atomic_write_bytes

TERRAIN_COLOURS = {"smooth_asphalt": "#4c72b0", "rough_asphalt": "#55a868", "gravel": "#c44e52", "brick": "#8172b2",
                   "dirt_road": "#ccb974", "unknown": "#bbbbbb"}


class ReportInputError(LogFormatError):
    """An output folder file the report cannot read (names the file and line)."""


def read_csv(path: Path, numeric: tuple[str, ...], required: bool = True) -> list[dict] | None:
    """Rows of a CSV with the ``numeric`` columns parsed (empty cells -> NaN); errors name the
    file and line."""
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

    fig, ax = plt.subplots(figsize=(9.5, h))
    ax.grid(alpha=0.3)
    return fig, ax


def _img(src: str, alt: str) -> str:
    return f'<img src="{src}" alt="{html.escape(alt)}">'


def _overview(summ: dict, over: list[dict] | None) -> str:
    tr = summ["trip"]
    dist = f"{tr['distance_m'] / 1000:.2f} km" if tr.get("distance_m") else "no speed channel"
    rows = [("source", tr.get("source")), ("start (UTC)", tr.get("start")), ("duration", f"{tr['duration_s']:.0f} s"),
            ("distance", dist), ("sha256", (tr.get("sha256") or "")[:16] + "...")]
    body = "<table>" + "".join(f"<tr><th>{k}</th><td>{html.escape(str(v))}</td></tr>" for k, v in rows) + "</table>"
    if over and "speed_mps" in over[0]:
        fig, ax = _fig(2.2)
        ax.plot([r["t"] for r in over], [3.6 * r["speed_mps"] for r in over], lw=1)
        ax.set_xlabel("time [s]")
        ax.set_ylabel("speed [km/h]")
        body += _img(_png(fig), "speed over time")
    return body


def _mass(summ: dict) -> str:
    m = summ["mass"]
    if m.get("total_kg") is None:
        head = f"<p class='bad'>No total mass: {html.escape(m.get('method', ''))}</p>"
    else:
        lo, hi = m["interval_95_kg"]
        head = (f"<p class='big'>{m['total_kg']:.0f} kg &plusmn; {1.96 * m['std_kg']:.0f} kg (95 %: {lo:.0f}-{hi:.0f})"
                f"</p><p>{html.escape(m['method'])}</p>")
    rows = "".join(f"<tr><td>{x['method']}</td><td>{x['estimator']}</td><td>{x['total_kg']:.0f}</td>"
                   f"<td>{x['std_kg']:.0f}</td></tr>" for x in m.get("methods", []))
    table = (f"<table><tr><th>method</th><th>estimator</th><th>total kg</th><th>std kg</th></tr>{rows}</table>"
             if rows else "")
    c = m.get("consistency")
    cons = (f"<p>Consistency: methods differ by {c['difference_kg']:.0f} kg = {c['z']:.1f} sigma "
            f"(limit {c['limit_z']:g}).</p>" if c else "")
    flags = "".join(f"<span class='flag'>{html.escape(f)}</span>" for f in m.get("flags", []))
    return head + table + cons + flags


def _estimators(summ: dict, traces: list[dict], truth: dict | None) -> str:
    est = summ["estimates"]
    if not est:
        return "<p class='bad'>No estimator ran on this trip (see the warnings).</p>"
    rows = "".join(
        f"<tr><td>{k}</td><td>{e['quantity']}</td><td>{_kg(e['value_kg'])}</td><td>{_kg(e['std_kg'])}</td>"
        f"<td>{'yes' if e['converged'] else 'no'}</td><td>{html.escape('; '.join(e.get('flags', [])))}</td></tr>"
        for k, e in est.items())
    out = ("<table><tr><th>estimator</th><th>quantity</th><th>value kg</th><th>std kg</th><th>converged</th>"
           f"<th>flags</th></tr>{rows}</table>")
    fused = summ["mass"].get("total_kg")
    unsprung = next((x["total_kg"] - est[x["estimator"]]["value_kg"] for x in summ["mass"].get("methods", [])
                     if x["method"] == "suspension"), None)
    for quantity, title in (("sprung_mass", "sprung mass"), ("total_mass", "total mass")):
        names = [k for k, e in est.items() if e["quantity"] == quantity]
        if not names:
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
        if ref is not None:
            ax.axhspan(0.9 * ref, 1.1 * ref, color="0.85", alpha=0.5, label="+-10 % of the fused value", zorder=0)
        if truth:
            tv = truth["masses"]["sprung_kg" if quantity == "sprung_mass" else "total_kg"]
            ax.axhline(tv, color="k", ls="--", lw=1, label=f"truth {tv:.0f} kg")
        ax.set_xlabel("time [s]")
        ax.set_ylabel(f"{title} [kg]")
        ax.legend(fontsize=7, ncol=4, loc="lower right")
        out += _img(_png(fig), f"{title} estimates over time")
    return out


def _terrain(summ: dict, rows: list[dict] | None, impulses: list[dict] | None) -> str:
    ter = summ.get("terrain")
    if not ter or rows is None:
        return "<p>No terrain step in this pipeline.</p>"
    fr = ", ".join(f"{k} {100 * v:.0f} %" for k, v in ter["fractions"].items())
    out = f"<p>{ter['segments']} segments: {html.escape(fr)}; {ter['impulses']} impulses.</p>"
    fig, ax = _fig(1.9)
    seen = set()
    for r in rows:
        c = TERRAIN_COLOURS.get(r["label"], "#444444")
        ax.axvspan(r["x_start_m"], r["x_end_m"], color=c, lw=0, label=None if r["label"] in seen else r["label"])
        seen.add(r["label"])
    for i in impulses or []:
        ax.axvline(i["x_start_m"], color="k", lw=1.2)
    ax.set_yticks([])
    ax.set_xlabel("distance [m]  (black lines: impulses)")
    ax.legend(fontsize=7, ncol=6, loc="upper center", bbox_to_anchor=(0.5, -0.45))
    out += _img(_png(fig), "terrain along the trip")
    if impulses:
        out += ("<table><tr><th>t s</th><th>distance m</th><th>peak-to-peak mm</th><th>ratio</th></tr>"
                + "".join(f"<tr><td>{i['t_start']:.1f}</td><td>{i['x_start_m']:.1f}</td>"
                          f"<td>{1000 * i['peak_to_peak_m']:.0f}</td><td>{i['ratio']:.1f}</td></tr>" for i in impulses)
                + "</table>")
    return out


def _longitudinal(summ: dict, over: list[dict] | None) -> str:
    parts = []
    for k, e in summ["estimates"].items():
        sel = e.get("selection")
        if not sel:
            continue
        fig, ax = _fig(2.2)
        names = list(sel["removed_fraction"])
        ax.barh(names, [100 * sel["removed_fraction"][n] for n in names], color="#c44e52")
        ax.set_xlabel("share of the trip the rule removes [%] (rules overlap)")
        parts.append(f"<p>{k}: {sel['kept_s']:.0f} s kept ({100 * sel['kept_fraction']:.0f} % of the trip).</p>"
                     + _img(_png(fig), f"{k} selection rules"))
        col = f"{k}_selected"
        if over and col in over[0]:
            fig, ax = _fig(1.6)
            ax.fill_between([r["t"] for r in over], [r[col] for r in over], step="mid", color="#55a868", lw=0)
            ax.set_ylim(0, 1.05)
            ax.set_ylabel("selected")
            ax.set_xlabel("time [s]")
            parts.append(_img(_png(fig), f"{k} selected samples over time"))
        break  # one selection (the models share it)
    return "".join(parts) or "<p>No longitudinal estimate on this trip.</p>"


def _quality(summ: dict) -> str:
    q = summ.get("data_quality") or {}
    chans = q.get("channels") or {}
    rows = "".join(f"<tr><td>{n}</td><td>{_f(c.get('rate_hz'), 1)}</td><td>{c.get('gaps') or 0}</td>"
                   f"<td>{_f(c.get('longest_gap_s'), 3)}</td><td>{c.get('out_of_order') or 0}</td>"
                   f"<td>{_f(None if c.get('saturated_fraction') is None else 100 * c['saturated_fraction'], 2)}</td></tr>"
                   for n, c in chans.items())
    issues = "".join(f"<li>{html.escape(i)}</li>" for i in q.get("issues", []))
    return ((f"<ul>{issues}</ul>" if issues else "<p>No gaps, clock jumps or saturation found.</p>")
            + "<table><tr><th>channel</th><th>source Hz</th><th>gaps</th><th>longest gap s</th>"
            f"<th>out of order</th><th>saturated %</th></tr>{rows}</table>")


def _kg(v) -> str:
    return "-" if v is None else f"{v:.0f}"


def _f(v, d: int) -> str:
    return "-" if v is None else f"{v:.{d}f}"


CSS = """body{font-family:sans-serif;max-width:1000px;margin:1em auto;color:#222}h1{font-size:1.4em}
h2{font-size:1.15em;border-bottom:1px solid #ccc;margin-top:1.5em}table{border-collapse:collapse;margin:.5em 0;
font-size:.85em}td,th{border:1px solid #ccc;padding:2px 6px;text-align:left}img{max-width:100%;display:block}
.big{font-size:1.5em;font-weight:bold}.bad{color:#a00;font-weight:bold}.flag{background:#fdd;padding:1px 6px;
margin-right:4px;border-radius:3px}@media print{section{page-break-inside:avoid}}"""

SCRIPT = """window.addEventListener('load',function(){var ok=Array.prototype.every.call(document.images,
function(i){return i.complete&&i.naturalWidth>0});document.body.setAttribute('data-images-ok',ok?'yes':'no');
document.body.setAttribute('data-images',document.images.length);});"""


def render(out_dir: Path) -> str:
    out_dir = Path(out_dir)
    sp = out_dir / "summary.json"
    if not sp.exists():
        raise ReportInputError(f"{sp}: not found (is this a vehest output folder?)")
    try:
        summ = json.loads(sp.read_text())
    except json.JSONDecodeError as exc:
        raise ReportInputError(f"{sp} line {exc.lineno}: not valid JSON ({exc.msg})") from None
    traces = read_csv(out_dir / "traces.csv", ("t", "value", "std"))
    terrain = read_csv(out_dir / "terrain.csv", ("t_start", "t_end", "x_start_m", "x_end_m"), required=False)
    impulses = read_csv(out_dir / "impulses.csv", ("t_start", "x_start_m", "peak_to_peak_m", "ratio"), required=False)
    over = None
    op = out_dir / "overview.csv"
    if op.exists():
        with open(op, newline="") as fh:
            cols = next(csv.reader(fh), [])
        over = read_csv(op, tuple(cols))
    truth = None
    tp = summ["trip"].get("truth")
    if tp and Path(tp).is_file():
        truth = json.loads(Path(tp).read_text())
    warnings = "".join(f"<li>{html.escape(w)}</li>" for w in summ.get("warnings", [])) or "<li>none</li>"
    sections = [("overview", "Trip", _overview(summ, over)), ("mass", "Mass", _mass(summ)),
                ("estimators", "Estimators" + (" (dashed: simulator truth)" if truth else ""),
                 _estimators(summ, traces, truth)),
                ("terrain", "Terrain", _terrain(summ, terrain, impulses)),
                ("longitudinal", "Longitudinal selection", _longitudinal(summ, over)),
                ("quality", "Data quality", _quality(summ)), ("warnings", "Warnings", f"<ul>{warnings}</ul>")]
    body = "".join(f'<section id="{i}"><h2>{t}</h2>{b}</section>' for i, t, b in sections)
    title = html.escape(Path(summ["trip"].get("source") or "trip").name)
    return (f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>vehest: {title}</title>"
            f"<style>{CSS}</style><script>{SCRIPT}</script></head><body><h1>vehest trip report: {title}</h1>"
            f"{body}<p><small>{summ['schema']}</small></p></body></html>")


def write_report(out_dir: Path) -> Path:
    text = render(out_dir)
    path = Path(out_dir) / "report.html"
    atomic_write_bytes(path, lambda tmp: Path(tmp).write_text(text, encoding="utf-8"))
    return path
