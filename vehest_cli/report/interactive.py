"""The interactive report's plots: Bokeh figures inlined in report.html (no network, no eval).

Three roots of one Bokeh document, each placed in its section of the page:

* ``explore``: stacked figures on one linked time axis (pan, zoom and a cursor that moves
  through all of them): speed with the longitudinal selection shaded, each sprung-mass and
  each total-mass estimator's trace with its 95 % band (the fused total and the simulator's
  truth as lines), the drive torque, the grade the longitudinal step used, the body's and
  the wheels' accelerations as min-max envelopes (``signals.csv``, at most 4000 bins), and
  the terrain labels and impulses along time;
* ``terrain``: terrain labels along distance with their legend and the impulses (the
  simulator's terrain beneath when its truth.json has it);
* ``spectra``: the accelerometers' power spectral densities, log-log.

The document is serialised by Bokeh (``standalone_docs_json_and_render_items``, arrays as
base64 float32) and placed in ``<script type="application/json">`` elements with ``<``, ``>``
and ``&`` escaped, so no string from a log can end the element; one fixed boot script, allowed
by its hash, hands it to ``Bokeh.embed.embed_items``.  BokehJS itself is inlined (its
``bokeh.min.js`` only, 1.3 MB) and allowed by its hash too.  Bokeh draws text (legends, axis
labels, tooltips' values) on a canvas or as DOM text, never as HTML from the data.
"""

from __future__ import annotations

import json

import numpy as np

from ..channels import CANONICAL

PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22",
           "#17becf")
TOOLS = "xpan,xwheel_zoom,xbox_zoom,reset,save"
FRAME_WIDTH = 960  # every plot's data area: the linked plots' time axes line up whatever their legends
BORDER_LEFT = 80
# the page's one script that touches the data: it only parses the JSON blocks and hands them
# to BokehJS; data-plots="rendered" once every plot is drawn (the browser test waits for it)
BOOT = ("(function(){function j(i){return JSON.parse(document.getElementById(i).textContent)}"
        "document.body.setAttribute('data-plots','embedding');"
        "Bokeh.embed.embed_items(j('vehest-docs'),j('vehest-render-items')).then(function(){"
        "document.body.setAttribute('data-plots','rendered');},"
        "function(e){document.body.setAttribute('data-plots','failed: '+e);});})();")


def bokeh_js() -> str:
    """BokehJS (``bokeh.min.js``) as one script's text."""
    from bokeh.resources import Resources

    return "\n".join(Resources(mode="inline", components=["bokeh"]).js_raw)


def _f32(x) -> np.ndarray:
    return np.asarray(x, dtype=np.float32)


def _number(v) -> float:
    """A CSV cell as a float (empty or not a number: NaN)."""
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("nan")


def _escape(doc) -> str:
    return json.dumps(doc, separators=(",", ":")).replace("<", "\\u003c").replace(">", "\\u003e") \
        .replace("&", "\\u0026")


def _unit(name: str) -> str:
    c = CANONICAL.get(name)
    return c.unit if c else ""


class _Stack:
    """Figures sharing one time axis and one cursor."""

    def __init__(self):
        from bokeh.models import Span

        self.figs = []
        self.cursor = Span(dimension="height", line_color="#555555", line_width=1, line_dash="dotted")

    def figure(self, title: str, y_label: str, height: int = 190):
        from bokeh.models import CrosshairTool
        from bokeh.plotting import figure

        f = figure(height=height, frame_width=FRAME_WIDTH, min_border_left=BORDER_LEFT, tools=TOOLS, title=title,
                   y_axis_label=y_label, active_drag="xpan", active_scroll=None, toolbar_location="right")
        if self.figs:
            f.x_range = self.figs[0].x_range
        f.add_tools(CrosshairTool(overlay=self.cursor))
        f.title.text_font_size = "11pt"
        self.figs.append(f)
        return f


def _hover(f, renderers, fields: list[tuple[str, str]]):
    from bokeh.models import HoverTool

    f.add_tools(HoverTool(renderers=renderers, tooltips=fields, mode="vline"))


_ITEMS: dict[str, dict[str, list]] = {}  # figure id -> legend label -> its renderers, until _legend


def _add(f, source, glyph, label: str | None):
    """``glyph`` on ``source`` as a renderer of ``f``, listed under ``label`` in its legend.  Not
    through the figure's glyph methods: they add a copy of every glyph for selections and one
    for a muted legend entry (a third of the page's models and of its build time); BokehJS
    derives those itself ("auto")."""
    r = f.add_glyph(source, glyph)
    if label is not None:
        _ITEMS.setdefault(f.id, {}).setdefault(label, []).append(r)
    return r


def _line(f, source, x: str, y: str, color: str, width: float, label=None, dash: str = "solid"):
    from bokeh.models import Line

    return _add(f, source, Line(x=x, y=y, line_color=color, line_width=width, line_dash=dash), label)


def _band(f, source, x: str, y1, y2: str, color: str, alpha: float, label=None):
    from bokeh.models import VArea

    return _add(f, source, VArea(x=x, y1=y1, y2=y2, fill_color=color, fill_alpha=alpha), label)


def _quad(f, source, color: str, bottom: float, top: float, label=None, line_width: float = 0):
    from bokeh.models import Quad

    return _add(f, source, Quad(left="a", right="b", bottom=bottom, top=top, fill_color=color,
                                line_color=color, line_width=line_width), label)


def _legend(f, where: str = "right"):
    """The figure's legend beside it (``above``: in one row); clicking an entry hides its lines."""
    from bokeh.core.properties import value
    from bokeh.models import Legend, LegendItem

    items = _ITEMS.pop(f.id, {})
    if not items:
        return
    f.add_layout(Legend(items=[LegendItem(label=value(k), renderers=v) for k, v in items.items()],
                        click_policy="hide", label_text_font_size="10pt", location="top_left",
                        orientation="horizontal" if where == "above" else "vertical"), where)


def _speed(stack: _Stack, signals: dict, over: dict):
    from bokeh.models import ColumnDataSource

    if "speed_mean" not in signals:
        return
    f = stack.figure("speed (shaded: kept by the longitudinal selection)", "speed [m/s]")
    src = ColumnDataSource({"t": _f32(signals["t_s"]), "v": _f32(signals["speed_mean"]),
                            "kmh": _f32(3.6 * np.asarray(signals["speed_mean"]))})
    sel = next((k for k in over if k.endswith("_selected")), None)
    if sel:
        t = np.asarray(over["t"], float)
        v = np.interp(t, np.asarray(signals["t_s"], float), np.nan_to_num(np.asarray(signals["speed_mean"], float)))
        keep = np.asarray(over[sel], float) > 0.5
        band = ColumnDataSource({"t": _f32(t), "y2": _f32(np.where(keep, v, 0.0))})
        _band(f, band, "t", 0.0, "y2", "#55a868", 0.35, "selected for the total mass")
    r = _line(f, src, "t", "v", "#333333", 1.3, "speed")
    _hover(f, [r], [("t", "@t{0.0} s"), ("speed", "@v{0.00} m/s (@kmh{0.0} km/h)")])
    _legend(f)


def _masses(stack: _Stack, summ: dict, traces: dict[str, dict], truth: dict | None):
    from bokeh.models import ColumnDataSource, Span

    est = summ["estimates"]
    fused = summ["mass"].get("total_kg")
    for quantity, title in (("sprung_mass", "sprung mass"), ("total_mass", "total mass")):
        names = [k for k, e in est.items() if e["quantity"] == quantity and k in traces]
        if not names:
            continue
        f = stack.figure(f"{title}: each line an estimator, its band the 95 % interval", f"{title} [kg]", 240)
        lines = []
        for i, k in enumerate(names):
            tr = traces[k]
            c = PALETTE[i % len(PALETTE)]
            s = np.nan_to_num(tr["std"])
            src = ColumnDataSource({"t": _f32(tr["t"]), "v": _f32(tr["value"]), "lo": _f32(tr["value"] - 1.96 * s),
                                    "hi": _f32(tr["value"] + 1.96 * s), "sd": _f32(tr["std"])})
            _band(f, src, "t", "lo", "hi", c, 0.15, k)
            lines.append(_line(f, src, "t", "v", c, 1.4, k))
        _hover(f, lines, [("t", "@t{0.0} s"), ("mass", "@v{0} kg (1 sigma @sd{0} kg)")])
        tv = (truth or {}).get("sprung_kg" if quantity == "sprung_mass" else "total_kg")
        f.y_range = _mass_range(names, est, traces, [fused if quantity == "total_mass" else None, tv])
        if quantity == "total_mass" and fused is not None:
            f.add_layout(Span(location=fused, dimension="width", line_color="#000000", line_width=1.5))
            _line(f, ColumnDataSource({"t": [], "v": []}), "t", "v", "#000000", 1.5, f"fused total {fused:.0f} kg")
        if tv is not None:
            f.add_layout(Span(location=tv, dimension="width", line_color="#000000", line_dash="dashed"))
            _line(f, ColumnDataSource({"t": [], "v": []}), "t", "v", "#000000", 1.0, f"truth {tv:.0f} kg", "dashed")
        _legend(f)


def _mass_range(names, est: dict, traces: dict, extra: list):
    """The y range of a mass plot: the traces' values after their first tenth (an early
    estimate far off, with a band of +-10^5 kg, would flatten every line), the final values
    and ``extra``, padded by 10 %; the view can be zoomed out from there."""
    from bokeh.models import Range1d

    vals = []
    for k in names:
        v = traces[k]["value"]
        v = v[int(0.1 * v.size):]
        vals.extend(v[np.isfinite(v)].tolist())
        if est[k].get("value_kg") is not None:
            vals.append(est[k]["value_kg"])
    extra = [x for x in extra if x is not None]
    if not vals and not extra:
        return Range1d(0, 1)
    lo, hi = np.quantile(vals, [0.02, 0.98]) if vals else (min(extra), max(extra))
    lo, hi = min([lo, *extra]), max([hi, *extra])
    pad = max(0.1 * (hi - lo), 0.02 * abs(hi), 10.0)
    return Range1d(lo - pad, hi + pad)


def _channels(stack: _Stack, signals: dict):
    """Torque, grade and the accelerations: the mean as a line, the bin's min-max as a band."""
    from bokeh.models import ColumnDataSource

    t = _f32(signals["t_s"])
    panels = [("drive torque", "torque [N m]", [("drive_torque_nm", 1.0, "at the wheels (longitudinal step)"),
                                                  ("wheel_torque", 1.0, "wheel_torque channel"),
                                                  ("engine_torque", 1.0, "engine_torque channel")]),
              ("grade the longitudinal step used", "grade [%]", [("grade_rad", 100.0, "grade")]),
              ("body accelerations (band: min-max per bin)", "[m/s^2]", [("accel_z_body", 1.0, "accel_z_body"),
                                                                          ("accel_x", 1.0, "accel_x")]),
              ("wheel (unsprung) vertical accelerations (band: min-max per bin)", "[m/s^2]",
               [(f"accel_z_{w}", 1.0, f"accel_z_{w}") for w in ("fl", "fr", "rl", "rr")]),
              ("body rates and steering", "[rad/s], [rad]", [("pitch_rate", 1.0, "pitch_rate"),
                                                            ("roll_rate", 1.0, "roll_rate"),
                                                            ("steering_angle", 1.0, "steering_angle")])]
    for title, y_label, series in panels:
        present = [s for s in series if f"{s[0]}_mean" in signals]
        if not present:
            continue
        f = stack.figure(title, y_label)
        lines = []
        for i, (name, scale, label) in enumerate(present):
            c = PALETTE[i % len(PALETTE)]
            unit = _unit(name)
            src = ColumnDataSource({"t": t, "m": _f32(scale * np.asarray(signals[f"{name}_mean"])),
                                    "lo": _f32(scale * np.asarray(signals[f"{name}_min"])),
                                    "hi": _f32(scale * np.asarray(signals[f"{name}_max"]))})
            _band(f, src, "t", "lo", "hi", c, 0.25, label)
            lines.append(_line(f, src, "t", "m", c, 1.1, label))
        _hover(f, lines, [("t", "@t{0.0} s"), ("mean", "@m{0.000}"), ("min-max", "@lo{0.000} to @hi{0.000}")]
               + ([("unit", _unit(present[0][0]))] if _unit(present[0][0]) else []))
        _legend(f)


MAX_LABELS = 12  # a terrain model has a handful of classes; more in a terrain.csv are drawn as one "other"


def _terrain_quads(f, rows: list[dict], x0: str, x1: str, y0: float, y1: float, colours: dict, seen: set):
    from collections import Counter

    from bokeh.models import ColumnDataSource

    common = {k for k, _ in Counter(r["label"] for r in rows).most_common(MAX_LABELS)}
    by_label: dict[str, list[dict]] = {}
    for r in rows:
        by_label.setdefault(r["label"] if r["label"] in common else "other", []).append(r)
    out = []
    for label, rs in by_label.items():
        src = ColumnDataSource({"a": _f32([r[x0] for r in rs]), "b": _f32([r[x1] for r in rs]),
                                "p": _f32([_number(r.get("probability")) for r in rs]),
                                "x": _f32([r["x_start_m"] for r in rs]), "t": _f32([_number(r.get("t_start")) for r in rs])})
        out.append(_quad(f, src, colours.get(label, "#444444"), y0, y1, None if label in seen else label))
        seen.add(label)
    return out


def _terrain_strip(stack: _Stack, rows: list[dict] | None, impulses: list[dict] | None, colours: dict):
    from bokeh.models import ColumnDataSource

    if not rows:
        return
    f = stack.figure("terrain along time (red: impulses)", "", 200)
    f.yaxis.visible = False
    qs = _terrain_quads(f, rows, "t_start", "t_end", 0.0, 1.0, colours, set())
    if impulses:
        src = ColumnDataSource({"a": _f32([i["t_start"] for i in impulses]),
                                "b": _f32([max(i["t_end"], i["t_start"] + 0.2) for i in impulses])})
        _quad(f, src, "#d62728", 0.0, 1.0, "impulse", line_width=2)
    _hover(f, qs, [("from", "@a{0.0} s"), ("distance", "@x{0} m"), ("probability", "@p{0.00}")])
    _legend(f, "above")  # a row above the strip: six labels do not fit beside a strip this low


def _terrain_distance(rows: list[dict] | None, impulses: list[dict] | None, truth_rows: list[dict] | None,
                      colours: dict):
    from bokeh.models import ColumnDataSource, HoverTool
    from bokeh.plotting import figure

    if not rows:
        return None
    f = figure(height=230 if truth_rows else 170, frame_width=FRAME_WIDTH, min_border_left=BORDER_LEFT, tools=TOOLS, x_axis_label="distance [m]",
               title="terrain along distance" + (" (upper band vehest, lower band the simulator's truth)"
                                                  if truth_rows else "") + "; red: impulses",
               active_drag="xpan", active_scroll=None)
    seen: set = set()
    y0 = 0.5 if truth_rows else 0.0
    qs = _terrain_quads(f, rows, "x_start_m", "x_end_m", y0, 1.0, colours, seen)
    if truth_rows:
        _terrain_quads(f, truth_rows, "x_start_m", "x_end_m", 0.0, 0.45, colours, seen)
    if impulses:
        src = ColumnDataSource({"a": _f32([i["x_start_m"] for i in impulses]),
                                "b": _f32([max(i["x_end_m"], i["x_start_m"] + 0.5) for i in impulses]),
                                "mm": _f32([1000 * i["peak_to_peak_m"] for i in impulses])})
        imp = _quad(f, src, "#d62728", y0, 1.0, "impulse", line_width=2)
        f.add_tools(HoverTool(renderers=[imp], tooltips=[("impulse at", "@a{0.0} m"), ("peak to peak", "@mm{0} mm")]))
    f.add_tools(HoverTool(renderers=qs, tooltips=[("from", "@a{0} m"), ("at", "@t{0.0} s"),
                                                  ("probability", "@p{0.00}")]))
    f.yaxis.visible = False
    _legend(f)
    return f


def _spectra(spectra: dict | None):
    from bokeh.models import ColumnDataSource, HoverTool
    from bokeh.plotting import figure

    if not spectra or "f_hz" not in spectra:
        return None
    fz = np.asarray(spectra["f_hz"], float)
    keep = fz > 0
    f = figure(height=320, frame_width=FRAME_WIDTH, min_border_left=BORDER_LEFT, tools="pan,wheel_zoom,box_zoom,reset,save", x_axis_type="log",
               y_axis_type="log", x_axis_label="frequency [Hz]", y_axis_label="PSD [(m/s^2)^2/Hz]",
               title="acceleration spectra (Welch, gap-free stretches only)", active_scroll=None)
    lines = []
    for i, (k, p) in enumerate((k, v) for k, v in spectra.items() if k.endswith("_psd")):
        p = np.asarray(p, float)
        ok = keep & np.isfinite(p) & (p > 0)
        src = ColumnDataSource({"f": _f32(fz[ok]), "p": _f32(p[ok])})
        lines.append(_line(f, src, "f", "p", PALETTE[i % len(PALETTE)], 1.3, k.removesuffix("_psd")))
    f.add_tools(HoverTool(renderers=lines, tooltips=[("f", "@f{0.00} Hz"), ("PSD", "@p{0.000e}")], mode="vline"))
    _legend(f)
    return f


def traces_by_estimator(rows: list[dict]) -> dict[str, dict[str, np.ndarray]]:
    out: dict[str, dict[str, list]] = {}
    for r in rows:
        d = out.setdefault(r["estimator"], {"t": [], "value": [], "std": []})
        for k in ("t", "value", "std"):
            d[k].append(r[k])
    return {k: {c: np.asarray(v, float) for c, v in d.items()} for k, d in out.items()}


def build(summ: dict, traces: list[dict], terrain: list[dict] | None, impulses: list[dict] | None,
          over: dict | None, signals: dict | None, spectra: dict | None, truth: dict | None,
          truth_terrain: list[dict] | None, colours: dict) -> dict:
    """``{"roots": {section: element id}, "docs": json text, "render_items": json text}``
    (roots only for the plots this trip has data for)."""
    from bokeh.embed.util import OutputDocumentFor, standalone_docs_json_and_render_items
    from bokeh.layouts import column

    stack = _Stack()
    signals = signals or {}
    _speed(stack, signals, over or {})
    _masses(stack, summ, traces_by_estimator(traces), truth)
    if signals:
        _channels(stack, signals)
    _terrain_strip(stack, terrain, impulses, colours)
    if stack.figs:
        stack.figs[-1].xaxis.axis_label = "time [s] (all plots above share this axis: drag to pan, "\
                                          "the wheel-zoom or box-zoom tool to zoom, double-click reset)"
    models = {}
    if stack.figs:
        models["explore"] = column(*stack.figs)
    for key, fig in (("terrain", _terrain_distance(terrain, impulses, truth_terrain, colours)),
                     ("spectra", _spectra(spectra))):
        if fig is not None:
            models[key] = fig
    if not models:
        return {"roots": {}, "docs": "{}", "render_items": "[]"}
    order = list(models)
    from bokeh.settings import settings

    # Bokeh's document validation looks for layout and renderer mistakes, logs them, changes
    # nothing: a tenth of the build; the browser test is what checks these plots
    setting = settings.perform_document_validation
    was_set, was = setting.is_set, setting()
    setting.set_value(False)
    try:
        with OutputDocumentFor(list(models.values())):
            docs, [item] = standalone_docs_json_and_render_items(list(models.values()))
    finally:  # as it was (a notebook user's own setting included)
        if was_set:
            setting.set_value(was)
        else:
            setting.unset_value()
    return stable_ids(docs, item.to_json(), order)


def stable_ids(docs: dict, item: dict, keys: list[str]) -> dict:
    """The document with its ids renumbered in order of appearance (Bokeh counts model ids
    per process and draws document and element ids at random; a report must be the same file
    whichever worker of a batch wrote it): the document ``vehest-doc``, its models ``v1``,
    ``v2``, ..., each root's element ``vehest-plot-<key>``."""
    ids: dict[str, str] = {}
    seen: set[int] = set()  # Bokeh's serialiser shares some dicts between places: rename each once

    def walk(x):
        if id(x) in seen:
            return
        if isinstance(x, (dict, list)):
            seen.add(id(x))
        if isinstance(x, dict):
            if isinstance(x.get("id"), str):
                x["id"] = ids.setdefault(x["id"], f"v{len(ids) + 1}")
            for v in x.values():
                walk(v)
        elif isinstance(x, list):
            for v in x:
                walk(v)

    [(docid, doc)] = docs.items()
    walk(doc)
    roots = dict(zip(keys, item["root_ids"]))
    render = {"docid": "vehest-doc", "roots": {ids[r]: f"vehest-plot-{k}" for k, r in roots.items()},
              "root_ids": [ids[r] for r in item["root_ids"]]}
    return {"roots": {k: f"vehest-plot-{k}" for k in keys}, "docs": _escape({"vehest-doc": doc}),
            "render_items": _escape([render])}
