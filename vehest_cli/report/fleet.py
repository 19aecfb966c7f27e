"""``fleet.html``: one page for a fleet, from ``fleet.parquet`` and ``mass_history.parquet`` only
(written by ``vehest batch``; rebuilt by ``vehest report --fleet OUT``).

Sections (element ids): ``summary`` (vehicles, trips, failures, overloads, payload changes),
``vehicles`` (per vehicle: its mass history as an inline SVG, each estimate with its 95 %
interval, payload changes and its limit marked; its terrain shares), ``overloads``, ``failed``
(each failed trip with its reason), ``trips`` (every trip with a link to its own report).
Tables sort by a click on their header (the one inline script, allowed by its hash).

Every string from the tables (vehicle and trip names come from file names) is escaped by
jinja2's autoescape or, in the SVG, by ``html.escape``; links are built from the folder
names, percent-encoded, and only to reports that exist below the output folder.
"""

from __future__ import annotations

import base64
import hashlib
import html
import math
from pathlib import Path
from urllib.parse import quote

from ..io.tripfile import atomic_write_bytes

CSS = """body{font-family:sans-serif;max-width:1300px;margin:1em auto;color:#222}h1{font-size:1.4em}
h2{font-size:1.15em;border-bottom:1px solid #ccc;margin-top:1.5em}table{border-collapse:collapse;margin:.5em 0;
font-size:.85em}td,th{border:1px solid #ccc;padding:2px 6px;text-align:left}th{cursor:pointer;background:#f3f3f3}
.num{text-align:right}.bad{color:#a00;font-weight:bold}.vehicle{margin:1em 0}svg text{font-size:11px}"""

SCRIPT = """document.addEventListener('DOMContentLoaded',function(){
document.querySelectorAll('table.sortable').forEach(function(t){
t.querySelectorAll('th').forEach(function(th,i){th.addEventListener('click',function(){
var b=t.tBodies[0],rows=Array.prototype.slice.call(b.rows),asc=th.getAttribute('data-dir')!=='asc';
rows.sort(function(x,y){var a=x.cells[i].getAttribute('data-v')||x.cells[i].textContent,
c=y.cells[i].getAttribute('data-v')||y.cells[i].textContent,na=parseFloat(a),nc=parseFloat(c);
var r=(!isNaN(na)&&!isNaN(nc))?na-nc:a.localeCompare(c);return asc?r:-r;});
rows.forEach(function(r){b.appendChild(r)});th.setAttribute('data-dir',asc?'asc':'desc');});});});
document.body.setAttribute('data-sortable',document.querySelectorAll('table.sortable').length);});"""


def _sha(text: str) -> str:
    return "'sha256-" + base64.b64encode(hashlib.sha256(text.encode()).digest()).decode() + "'"


CSP = (f"default-src 'none'; img-src data:; style-src {_sha(CSS)}; script-src {_sha(SCRIPT)}; "
       "base-uri 'none'; form-action 'none'; object-src 'none'")

TERRAIN_PREFIX = "terrain_"


def finite_or_none(v) -> float | None:
    """``v`` as a finite float, else None (a table cell may be None, NaN or text)."""
    try:
        v = float(v)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


_num = finite_or_none


def _kg(v) -> str:
    v = _num(v)
    return "-" if v is None else f"{v:.0f}"


def _link(out_dir: Path, vehicle, trip) -> str | None:
    """A relative link to the trip's report when it exists inside ``out_dir`` (names from the
    table are never trusted to stay inside it)."""
    if not isinstance(vehicle, str) or not isinstance(trip, str) or not vehicle or not trip:
        return None
    if any(p in ("", ".", "..") or "/" in p or "\\" in p for p in (vehicle, trip)):
        return None
    page = out_dir / vehicle / trip / "report.html"
    try:
        if not page.is_file() or not page.resolve().is_relative_to(out_dir.resolve()):
            return None
    except OSError:
        return None
    return f"{quote(vehicle)}/{quote(trip)}/report.html"


def history_svg(rows: list[dict], limit: float | None, width: int = 1100, height: int = 220) -> str:
    """A vehicle's mass history: each estimate (trip or segment, in time order) a point with its
    95 % interval, payload changes ringed red, the limit a dashed line.  Text escaped."""
    pts = [(r, _num(r["total_mass_kg"]), _num(r["total_mass_std_kg"]) or 0.0) for r in rows]
    pts = [(r, v, s) for r, v, s in pts if v is not None]
    if not pts:
        return ""
    lo = min(v - 1.96 * s for _, v, s in pts)
    hi = max(v + 1.96 * s for _, v, s in pts)
    if limit is not None:
        lo, hi = min(lo, limit), max(hi, limit)
    pad = 0.08 * (hi - lo or max(hi, 1.0))
    lo, hi = lo - pad, hi + pad
    left, right, top, bottom = 70, 20, 15, 30
    w, h = width - left - right, height - top - bottom
    n = len(pts)

    def x(i):
        return left + (w * (i + 0.5) / n)

    def y(v):
        return top + h * (hi - v) / (hi - lo)

    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" role="img" '
           f'aria-label="mass history">',
           f'<rect x="{left}" y="{top}" width="{w}" height="{h}" fill="#fafafa" stroke="#ccc"/>']
    for k in range(5):
        v = lo + (hi - lo) * k / 4
        out.append(f'<line x1="{left}" x2="{left + w}" y1="{y(v):.1f}" y2="{y(v):.1f}" stroke="#e3e3e3"/>'
                   f'<text x="{left - 6}" y="{y(v) + 4:.1f}" text-anchor="end">{v:.0f}</text>')
    out.append(f'<text x="12" y="{top + h / 2:.0f}" transform="rotate(-90 12 {top + h / 2:.0f})" '
               f'text-anchor="middle">total mass [kg]</text>')
    if limit is not None:
        out.append(f'<line x1="{left}" x2="{left + w}" y1="{y(limit):.1f}" y2="{y(limit):.1f}" stroke="#a00" '
                   f'stroke-dasharray="6 4"/><text x="{left + w - 4}" y="{y(limit) - 4:.1f}" text-anchor="end" '
                   f'fill="#a00">limit {limit:.0f} kg</text>')
    for i, (r, v, s) in enumerate(pts):
        flags = str(r.get("flags") or "")
        colour = "#a00" if "overload" in flags else "#1f5aa6"
        tip = html.escape(f"{r.get('trip')}" + (f" segment {int(r['segment'])}" if _num(r.get("segment")) else "")
                          + f": {v:.0f} +- {1.96 * s:.0f} kg" + (f" ({flags})" if flags else ""))
        out.append(f'<g><title>{tip}</title><line x1="{x(i):.1f}" x2="{x(i):.1f}" y1="{y(v - 1.96 * s):.1f}" '
                   f'y2="{y(v + 1.96 * s):.1f}" stroke="{colour}" stroke-width="2"/>'
                   f'<circle cx="{x(i):.1f}" cy="{y(v):.1f}" r="4" fill="{colour}"/>'
                   + (f'<circle cx="{x(i):.1f}" cy="{y(v):.1f}" r="8" fill="none" stroke="#d62728" stroke-width="2"/>'
                      if "payload_change" in flags else "") + "</g>")
    out.append(f'<text x="{left + w / 2:.0f}" y="{height - 8}" text-anchor="middle">trips (and segments between '
               f'long stops) in time order; bars: 95 % intervals; red rings: payload changes</text></svg>')
    return "".join(out)


def fleet_context(fleet, history, out_dir: Path) -> dict:
    """What the template shows, from the two tables."""
    out_dir = Path(out_dir)
    recs = fleet.to_dict("records")
    hist = history.to_dict("records")
    ok = [r for r in recs if r.get("status") == "ok"]
    failed = [r for r in recs if r.get("status") != "ok"]
    terrain_cols = sorted(c for c in fleet.columns if c.startswith(TERRAIN_PREFIX))
    vehicles = []
    for v in sorted({str(r.get("vehicle")) for r in recs}):
        vh = [h for h in hist if str(h.get("vehicle")) == v]
        vt = [r for r in ok if str(r.get("vehicle")) == v]
        limits = {_num(h.get("limit_kg")) for h in vh} - {None}
        limit = max(limits) if limits else None
        dist = [(_num(r.get("distance_m")) or 0.0) for r in vt]
        shares = []
        for c in terrain_cols:
            tot = sum(dist)
            val = sum((_num(r.get(c)) or 0.0) * d for r, d in zip(vt, dist)) / tot if tot > 0 else None
            if val:
                shares.append((c[len(TERRAIN_PREFIX):], f"{100 * val:.0f} %"))
        masses = [_num(h.get("total_mass_kg")) for h in vh if _num(h.get("total_mass_kg")) is not None]
        vehicles.append({"name": v, "trips": len(vt), "failed": sum(str(r.get("vehicle")) == v for r in failed),
                         "svg": history_svg(vh, limit), "limit": _kg(limit),
                         "range": f"{min(masses):.0f}-{max(masses):.0f}" if masses else "-",
                         "changes": sum("payload_change" in str(h.get("flags") or "") for h in vh),
                         "overloads": sum("overload" in str(h.get("flags") or "") for h in vh), "terrain": shares})
    over = [{"vehicle": h.get("vehicle"), "trip": h.get("trip"), "mass": _kg(h.get("total_mass_kg")),
             "lo": _kg((_num(h.get("total_mass_kg")) or 0) - 1.96 * (_num(h.get("total_mass_std_kg")) or 0)),
             "limit": _kg(h.get("limit_kg")), "link": _link(out_dir, h.get("vehicle"), h.get("trip"))}
            for h in hist if "overload" in str(h.get("flags") or "")]
    trips = [{"vehicle": r.get("vehicle"), "trip": r.get("trip"), "start": str(r.get("start") or "-"),
              "duration": _kg(r.get("duration_s")), "km": "-" if _num(r.get("distance_m")) is None else
              f"{_num(r['distance_m']) / 1000:.1f}", "mass": _kg(r.get("total_mass_kg")),
              "mass_v": _num(r.get("total_mass_kg")),
              "interval": "-" if _num(r.get("total_mass_low_kg")) is None else
              f"{_kg(r.get('total_mass_low_kg'))}-{_kg(r.get('total_mass_high_kg'))}",
              "flags": str(r.get("mass_flags") or ""), "link": _link(out_dir, r.get("vehicle"), r.get("trip"))}
             for r in ok]
    fails = [{"vehicle": r.get("vehicle") or "-", "trip": r.get("trip") or "-", "source": r.get("source") or "-",
              "error": r.get("error") or "-", "exit_code": _kg(r.get("exit_code"))} for r in failed]
    return {"vehicles": vehicles, "overloads": over, "trips": trips, "failed": fails,
            "summary": {"vehicles": len(vehicles), "trips": len(recs), "ok": len(ok), "failed": len(failed),
                        "overloads": len(over), "changes": sum(v["changes"] for v in vehicles)}}


def render_fleet(out_dir: Path) -> str:
    import jinja2
    import pandas as pd
    from markupsafe import Markup

    from .html import ReportInputError

    out_dir = Path(out_dir)
    tables = {}
    for name in ("fleet.parquet", "mass_history.parquet"):
        p = out_dir / name
        if not p.is_file():
            raise ReportInputError(f"{p}: not found (is this a vehest batch output folder?)")
        try:
            tables[name] = pd.read_parquet(p)
        except Exception as exc:  # noqa: BLE001 - any unreadable table is the same message
            raise ReportInputError(f"{p}: not a readable parquet table ({type(exc).__name__})") from None
    env = jinja2.Environment(loader=jinja2.PackageLoader("vehest_cli.report", "templates"), autoescape=True,
                             undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True)
    ctx = fleet_context(tables["fleet.parquet"], tables["mass_history.parquet"], out_dir)
    for v in ctx["vehicles"]:
        v["svg"] = Markup(v["svg"])  # built above with every string escaped
    return env.get_template("fleet.html.j2").render(csp=CSP, css=Markup(CSS), script=Markup(SCRIPT),
                                                    title=out_dir.resolve().name, **ctx)


def write_fleet_page(out_dir: Path) -> Path:
    text = render_fleet(out_dir)
    path = Path(out_dir) / "fleet.html"
    atomic_write_bytes(path, lambda tmp: Path(tmp).write_text(text, encoding="utf-8"))
    return path
