"""Fusion against its analytic form, summary.json against its JSON Schema on every sample, the
HTML report (self-contained, every section), `vehest report` on good and corrupt folders, and
the report in headless Chromium."""

from __future__ import annotations

import csv
import json
import shutil
import subprocess

import numpy as np
import pytest

from vehest_cli.estimators.fusion import FusionSettings, fuse

from .conftest import DEFAULT_CONFIG, REPO

SCHEMA = json.loads((REPO / "vehest_cli" / "report" / "summary.schema.json").read_text())
SECTIONS = ("overview", "mass", "why", "explore", "estimators", "terrain", "longitudinal", "spectra", "quality",
            "warnings", "settings")


def _est(v, s, q="sprung_mass"):
    return {"quantity": q, "value_kg": v, "std_kg": s}


def test_fusion_selects_the_better_supported_method_and_checks_the_other_by_default():
    fs = FusionSettings(sprung_model_rel_sd=0.0, unsprung_sd_kg=0.0)
    m = fuse({"pc_ml": _est(1300.0, 30.0), "longitudinal": _est(1500.0, 40.0, "total_mass")}, 164.0, fs)
    assert m["total_kg"] == 1464.0 and m["std_kg"] == 30.0  # the suspension's 1300 + 164, its std
    assert m["interval_95_kg"] == pytest.approx([1464 - 1.96 * 30, 1464 + 1.96 * 30])
    assert m["consistency"]["z"] == pytest.approx(36 / 50) and m["flags"] == []
    assert "better-supported" in m["method"] and "the longitudinal's 1500 kg (longitudinal) agrees within 0.7 sigma" in m["method"]
    m = fuse({"pc_ml": _est(1300.0, 50.0), "longitudinal": _est(1500.0, 40.0, "total_mass")}, 164.0, fs)
    assert m["total_kg"] == 1500.0 and m["std_kg"] == 40.0


def test_fusion_weights_by_inverse_variance_when_asked_and_the_methods_agree():
    fs = FusionSettings(sprung_model_rel_sd=0.0, unsprung_sd_kg=0.0, combine="inverse_variance")
    m = fuse({"pc_ml": _est(1300.0, 30.0), "longitudinal": _est(1500.0, 40.0, "total_mass")}, 164.0, fs)
    a, b, wa, wb = 1464.0, 1500.0, 1 / 30 ** 2, 1 / 40 ** 2
    assert m["total_kg"] == pytest.approx((wa * a + wb * b) / (wa + wb))
    assert m["std_kg"] == pytest.approx(np.sqrt(1 / (wa + wb)))
    assert m["consistency"]["z"] == pytest.approx(36 / 50) and m["flags"] == []


def test_fusion_flags_a_disagreement_and_keeps_the_better_supported_method():
    """Suspension 1164 +- 11 (its 5 kg and the unsprung 10 kg; no extra relative sd) against the
    powertrain's 1600 +- 30: not averaged; the smaller std's value alone, flagged.  With the
    default 5 % the suspension's std is sqrt(5^2 + 50^2 + 10^2) = 51.2 kg: the powertrain's."""
    fs0 = FusionSettings(sprung_model_rel_sd=0.0)
    m = fuse({"pc_ml_pitch": _est(1000.0, 5.0), "longitudinal": _est(1600.0, 30.0, "total_mass")}, 164.0, fs0)
    assert "methods_disagree" in m["flags"]
    assert m["total_kg"] == 1164.0 and m["std_kg"] == pytest.approx(np.hypot(5.0, 10.0))
    assert m["interval_95_kg"] == pytest.approx([1164 - 1.96 * np.hypot(5, 10), 1164 + 1.96 * np.hypot(5, 10)])
    assert {x["estimator"] for x in m["methods"]} == {"pc_ml_pitch", "longitudinal"}
    m = fuse({"pc_ml_pitch": _est(1000.0, 50.0), "longitudinal": _est(1600.0, 30.0, "total_mass")}, 164.0, fs0)
    assert m["total_kg"] == 1600.0 and "methods_disagree" in m["flags"]
    m = fuse({"pc_ml_pitch": _est(1000.0, 5.0), "longitudinal": _est(1600.0, 30.0, "total_mass")}, 164.0)
    susp = next(x for x in m["methods"] if x["method"] == "suspension")
    assert susp["std_kg"] == pytest.approx(np.sqrt(5.0 ** 2 + 50.0 ** 2 + 10.0 ** 2)) and m["total_kg"] == 1600.0


def test_a_sprung_estimate_away_from_the_others_is_flagged_and_passed_over():
    """Four sprung estimators, one 10 % low with a narrow interval (the independent check's
    rls): flagged, and the fusion takes the next-ranked consistent one."""
    from vehest_cli.estimators.fusion import inconsistent_sprung

    sprung = {"pc_ml_pitch": (1170.0, 8.0), "pc_ml": (1290.0, 40.0), "exact_ml": (1300.0, 40.0), "ekf": (1280.0, 50.0)}
    bad = inconsistent_sprung(sprung)
    assert set(bad) == {"pc_ml_pitch"} and "passed over" in bad["pc_ml_pitch"]
    assert inconsistent_sprung({"a": (1000.0, 5.0), "b": (1300.0, 5.0)}) == {}  # two: no majority to judge by
    ests = {k: dict(_est(v, s), flags=["inconsistent_with_others"] if k in bad else []) for k, (v, s) in sprung.items()}
    m = fuse(ests, 164.0, sprung_order=("pc_ml_pitch", "pc_ml", "exact_ml", "ekf"))
    assert m["methods"][0]["estimator"] == "pc_ml"


def test_fusion_adds_the_model_floor_to_a_sprung_estimate_and_passes_a_lone_method():
    m = fuse({"pc_ml": _est(1300.0, 5.0)}, 164.0, FusionSettings(sprung_model_rel_sd=0.03))
    assert m["total_kg"] == 1464.0
    assert m["std_kg"] == pytest.approx(np.sqrt(5 ** 2 + (0.03 * 1300) ** 2 + 10 ** 2))
    m = fuse({"pc_ml": _est(1300.0, 5.0)}, 164.0)  # by default 5 % and the unsprung mass's 10 kg are added
    assert m["std_kg"] == pytest.approx(np.sqrt(5 ** 2 + (0.05 * 1300) ** 2 + 10 ** 2))
    m = fuse({"pc_ml": _est(1300.0, 5.0)}, 164.0, FusionSettings(sprung_model_rel_sd=0.0))
    assert m["std_kg"] == pytest.approx(np.sqrt(5 ** 2 + 10 ** 2))
    assert fuse({}, 164.0)["flags"] == ["no_estimate"]


@pytest.fixture(scope="module")
def outputs(tmp_path_factory):
    from vehest_cli.cli import main

    made = {}
    for log in ("ride/mixed_ride.blf", "commute/commute.blf", "demo_drive.mcap"):
        out = tmp_path_factory.mktemp(log.split("/")[-1].split(".")[0])
        with pytest.raises(SystemExit) as exc:
            main(["-q", "estimate", str(REPO / "sample_logs" / log), "-c", str(DEFAULT_CONFIG), "-o", str(out)])
        assert exc.value.code == 0
        made[log] = out
    return made


def test_every_summary_validates_against_the_schema(outputs):
    import jsonschema

    for out in outputs.values():
        jsonschema.validate(json.loads((out / "summary.json").read_text()), SCHEMA)


def test_the_schema_rejects_what_it_must():
    import jsonschema

    bad = {"schema": "vehest.summary/1", "trip": {}, "estimates": {}, "mass": {}, "terrain": None, "warnings": []}
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, SCHEMA)


def _outside_scripts(text: str) -> str:
    import re

    return re.sub(r"<script\b[^>]*>.*?</script>", "", text, flags=re.S)


@pytest.mark.parametrize("static", [False, True])
def test_report_is_self_contained_and_has_every_section(outputs, static):
    import re

    from vehest_cli.report.html import render

    d = outputs["ride/mixed_ride.blf"]
    text = render(d, static=True) if static else (d / "report.html").read_text()
    for sec in SECTIONS:
        assert f'id="{sec}"' in text
    html = _outside_scripts(text)  # (BokehJS's own source names a CDN for MathJax it never loads here;
    # the policy forbids any load, and the browser test sees no refused one)
    assert not re.search(r'(?:src|href)\s*=\s*["\'](?!data:|#)', html)  # nothing fetched from anywhere
    assert "http://" not in html and "https://" not in html
    if static:
        assert text.count("<img") >= 6  # speed, two mass plots, terrain, two selection plots, spectra
    else:
        assert "<img" not in text and text.count('class="plot"') == 3  # explore, terrain, spectra
    assert "truth" in text  # the simulator's truth.json is beside the sample log


def test_a_trip_without_estimates_still_gets_a_report_saying_why(tmp_path):
    from vehest_cli.cli import main
    from vehest_cli.io.tripfile import TripTable, write_trip

    t = np.arange(3000) / 100.0
    write_trip(TripTable({"t": t, "speed": np.full(t.size, 10.0)}, {"rate_hz": 100.0}), tmp_path / "bare.parquet")
    with pytest.raises(SystemExit) as exc:
        main(["-q", "estimate", str(tmp_path / "bare.parquet"), "-o", str(tmp_path / "o")])
    assert exc.value.code == 0
    text = (tmp_path / "o" / "report.html").read_text()
    assert "No estimator ran on this trip" in text and "no estimator could run" in text


def test_vehest_report_rebuilds_and_names_the_corrupt_line(outputs, tmp_path, capsys):
    from vehest_cli.cli import main

    d = tmp_path / "o"
    shutil.copytree(outputs["ride/mixed_ride.blf"], d)
    (d / "report.html").unlink()
    with pytest.raises(SystemExit) as exc:
        main(["report", str(d)])
    assert exc.value.code == 0 and (d / "report.html").exists()
    lines = (d / "traces.csv").read_text().splitlines()
    lines[7] = lines[7].replace(lines[7].split(",")[3], "abc", 1)
    (d / "traces.csv").write_text("\n".join(lines) + "\n")
    before = (d / "report.html").read_bytes()
    with pytest.raises(SystemExit) as exc:
        main(["report", str(d)])
    assert exc.value.code == 3
    err = capsys.readouterr().err
    assert "traces.csv line 8" in err and "Traceback" not in err
    assert (d / "report.html").read_bytes() == before  # the old report is not lost


def test_the_interactive_page_is_the_same_file_whatever_the_process_did_before(outputs):
    from bokeh.plotting import figure

    from vehest_cli.report.html import render

    d = outputs["ride/mixed_ride.blf"]
    first = render(d)
    figure().line([0, 1], [0, 1])  # Bokeh's per-process model counter moves on
    assert render(d) == first == (d / "report.html").read_text()  # and as the estimate wrote it


def test_building_a_page_leaves_bokehs_validation_setting_as_it_was(outputs):
    from bokeh.settings import settings

    from vehest_cli.report.html import render

    setting = settings.perform_document_validation
    render(outputs["demo_drive.mcap"])
    assert not setting.is_set and setting() is True  # the default, untouched
    setting.set_value(False)  # a notebook user's own choice survives too
    try:
        render(outputs["demo_drive.mcap"])
        assert setting.is_set and setting() is False
    finally:
        setting.unset_value()


def test_a_terrain_table_with_many_labels_gets_a_bounded_legend(outputs, tmp_path):
    from vehest_cli.report.html import render
    from vehest_cli.report.interactive import MAX_LABELS

    d = tmp_path / "o"
    shutil.copytree(outputs["ride/mixed_ride.blf"], d)
    with open(d / "terrain.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    for i, r in enumerate(rows):
        r["label"] = f"class_{i}"  # one label a segment: a foreign or hostile file
    with open(d / "terrain.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    labels = _legend_labels(json.loads(_Page(render(d)).data_blocks["vehest-docs"]))
    terrain = {x for x in labels if x.startswith("class_") or x == "other"}
    assert len(terrain) == MAX_LABELS + 1 and "other" in terrain


def test_a_foreign_signals_table_is_refused_naming_the_file(outputs, tmp_path, capsys):
    from vehest_cli.cli import main

    out = tmp_path / "o"
    shutil.copytree(outputs["demo_drive.mcap"], out)
    before = (out / "report.html").read_bytes()
    with open(out / "signals.csv") as fh:
        width = len(fh.readline().split(","))
    with open(out / "signals.csv", "a") as fh:  # far more rows than vehest writes
        fh.write((",".join(["1"] * width) + "\n") * 30_000)
    with pytest.raises(SystemExit) as exc:
        main(["report", str(out)])
    assert exc.value.code == 3
    err = capsys.readouterr().err
    assert "signals.csv" in err and "more than" in err and "Traceback" not in err
    assert (out / "report.html").read_bytes() == before


def _chromium():
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


CHROMIUM_ONLY = pytest.mark.skipif(_chromium() is None, reason="headless Chromium not installed (Debian package "
                                   "'chromium'; .ci/run installs it when apt-get is available)")


def _browse(page, tmp_path, height: int = 4000):
    """The DOM Chromium built, the console lines it logged and a screenshot, with every host
    unresolvable (a page that fetched anything would log a refused or failed load)."""
    import matplotlib.image as mpimg

    base = [_chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--host-resolver-rules=MAP * ~NOTFOUND",
            "--virtual-time-budget=10000"]
    run = subprocess.run(base + ["--enable-logging=stderr", "--v=0", "--dump-dom", page.as_uri()],
                         capture_output=True, text=True, timeout=120)
    console = [ln for ln in run.stderr.splitlines() if ":CONSOLE" in ln and "[bokeh " not in ln]
    shot = tmp_path / "shot.png"
    subprocess.run(base + [f"--window-size=1400,{height}", f"--screenshot={shot}", page.as_uri()],
                   capture_output=True, timeout=120)
    return run.stdout, console, mpimg.imread(shot)


@CHROMIUM_ONLY
def test_report_renders_in_headless_chromium(outputs, tmp_path):
    import re

    from vehest_cli.report.html import TERRAIN_COLOURS

    page = (outputs["ride/mixed_ride.blf"] / "report.html").resolve()
    dom, console, img = _browse(page, tmp_path)
    assert console == []  # no error, no refused script, style or load
    assert 'data-plots="rendered"' in dom
    for sec in SECTIONS:
        assert f'id="{sec}"' in dom
    # each plot's root element holds BokehJS's view (its canvases are in a shadow root)
    roots = re.findall(r'<div id="[^"]+" class="plot"><div class="bk-(\w+)"', dom)
    assert roots == ["Column", "Figure", "Figure"]
    assert img.shape[0] >= 3000 and img[..., :3].std() > 0.05  # not a blank page
    # the canvases drew: the terrain colours (plotted nowhere but by BokehJS) are on screen
    rgb = (img[..., :3] * 255).round().astype(int)
    for label in ("brick", "gravel"):
        c = np.array([int(TERRAIN_COLOURS[label][i:i + 2], 16) for i in (1, 3, 5)])
        assert (np.abs(rgb - c).max(axis=-1) <= 2).sum() > 2000, label


@CHROMIUM_ONLY
def test_the_static_report_renders_in_headless_chromium(outputs, tmp_path):
    d = tmp_path / "o"
    shutil.copytree(outputs["ride/mixed_ride.blf"], d)
    from vehest_cli.report.html import write_report

    dom, console, img = _browse(write_report(d, static=True).resolve(), tmp_path)
    assert console == []
    assert 'data-images-ok="yes"' in dom, "an image failed to load"
    assert img.shape[0] >= 3000 and img[..., :3].std() > 0.05


# -- injection (issue 14): every string escaped, scripts forbidden, nothing read from elsewhere --

PAYLOAD = '<img src=x onerror=alert(1)>"\'><script>alert(2)</script>'


class _Page:
    """What an HTML parser (the standard library's, not ours) sees in a page."""

    def __init__(self, text: str):
        from html.parser import HTMLParser

        self.tags, self.attrs, self.styles, self.csp = [], [], [], None
        self.scripts, self.data_blocks = [], {}  # executable scripts' texts; JSON blocks by id
        page = self

        class P(HTMLParser):
            inside = None

            def handle_starttag(self, tag, attrs):
                page.tags.append(tag)
                page.attrs.extend((tag, k, v) for k, v in attrs)
                d = dict(attrs)
                if tag == "meta" and d.get("http-equiv") == "Content-Security-Policy":
                    page.csp = d["content"]
                self.inside = (tag, d) if tag in ("script", "style") else None
                self.text = []

            def handle_data(self, data):
                if self.inside:
                    self.text.append(data)

            def handle_endtag(self, tag):
                if self.inside:
                    kind, d = self.inside
                    text = "".join(self.text)
                    if kind == "style":
                        page.styles.append(text)
                    elif d.get("type") == "application/json":
                        page.data_blocks[d["id"]] = text
                    else:
                        page.scripts.append(text)
                self.inside = None

        P().feed(text)


def _sha256_source(text: str) -> str:
    import base64
    import hashlib

    return "'sha256-" + base64.b64encode(hashlib.sha256(text.encode()).digest()).decode() + "'"


def _hostile_summary(d):
    """Payloads in every free-text field the schema allows."""
    summ = json.loads((d / "summary.json").read_text())
    summ["trip"]["source"] = f"/logs/{PAYLOAD}.blf"
    est = summ["estimates"]
    key = next(iter(est))
    est[PAYLOAD] = est.pop(key)
    for m in summ["mass"]["methods"]:
        m["estimator"] = PAYLOAD if m["estimator"] == key else m["estimator"]
    summ["mass"]["method"] = PAYLOAD
    summ["warnings"].append(PAYLOAD)
    chans = summ["data_quality"]["channels"]
    chans[PAYLOAD] = chans.pop(next(iter(chans)))
    summ["data_quality"]["issues"].append(PAYLOAD)
    (d / "summary.json").write_text(json.dumps(summ))
    for name, col, old in (("traces.csv", "estimator", key), ("terrain.csv", "label", "gravel")):
        with open(d / name, newline="") as fh:  # the plots' legends: an estimator and a terrain label
            rows = list(csv.DictReader(fh))
        for r in rows:
            r[col] = PAYLOAD if r[col] == old else r[col]
        with open(d / name, "w", newline="") as fh:
            w = csv.DictWriter(fh, list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    return summ


def _legend_labels(doc) -> set[str]:
    """Every legend label in a Bokeh document's JSON."""
    out = set()
    if isinstance(doc, dict):
        if doc.get("name") == "LegendItem":
            lab = doc["attributes"]["label"]
            out.add(lab.get("value") if isinstance(lab, dict) else lab)
        for v in doc.values():
            out |= _legend_labels(v)
    elif isinstance(doc, list):
        for v in doc:
            out |= _legend_labels(v)
    return out


@pytest.mark.parametrize("static", [True, False])
def test_no_string_from_a_summary_reaches_the_page_unescaped(outputs, tmp_path, static):
    import jsonschema

    from vehest_cli.report import interactive
    from vehest_cli.report.html import SCRIPT, render

    d = tmp_path / "o"
    shutil.copytree(outputs["ride/mixed_ride.blf"], d)
    jsonschema.validate(_hostile_summary(d), SCHEMA)  # valid: the schema cannot stop these
    text = render(d, static=static)
    page = _Page(text)
    assert not any(k.startswith("on") for _, k, _ in page.attrs)
    assert all(v.startswith("data:image/png;base64,") for t, k, v in page.attrs if t == "img" and k == "src")
    assert "&lt;img src=x onerror=alert(1)&gt;" in text
    if static:
        assert page.scripts == [SCRIPT] and not page.data_blocks
        return
    # the executable scripts are fixed texts (no data in them); the data are JSON blocks that an
    # HTML parser reads back whole, the payload intact as a legend label (drawn as text)
    assert page.scripts == [SCRIPT, interactive.bokeh_js(), interactive.BOOT]
    assert set(page.data_blocks) == {"vehest-docs", "vehest-render-items"}
    assert "<" not in "".join(page.data_blocks.values())
    docs = json.loads(page.data_blocks["vehest-docs"])
    assert PAYLOAD in _legend_labels(docs)


@pytest.mark.parametrize("static", [True, False])
def test_the_page_forbids_scripts_and_loads_but_its_own(outputs, static):
    from vehest_cli.report.html import render

    page = _Page(render(outputs["ride/mixed_ride.blf"], static=static))
    csp = dict(p.strip().split(" ", 1) for p in page.csp.split(";"))
    assert csp["default-src"] == "'none'" and csp["img-src"] == "data:" and csp["object-src"] == "'none'"
    # every executable inline script by its hash, nothing else (no 'unsafe-inline', no 'unsafe-eval')
    assert csp["script-src"].split() == [_sha256_source(s) for s in page.scripts]
    assert len(page.scripts) == (1 if static else 3)
    assert csp["style-src"] == (_sha256_source(page.styles[0]) if static else "'unsafe-inline'")


def test_a_truth_path_in_a_summary_is_never_read(outputs, tmp_path):
    from vehest_cli.report.html import render

    elsewhere = tmp_path / "elsewhere.json"
    elsewhere.write_text(json.dumps({"masses": {"sprung_kg": 4321.0, "total_kg": 9876.0}}))
    d = tmp_path / "o"
    shutil.copytree(outputs["ride/mixed_ride.blf"], d)
    assert (d / "truth.json").exists()  # copied beside the outputs by vehest estimate
    (d / "truth.json").unlink()
    summ = json.loads((d / "summary.json").read_text())
    summ["trip"]["truth"] = str(elsewhere)
    (d / "summary.json").write_text(json.dumps(summ))
    text = render(d)
    assert "simulator truth" not in text
    (d / "truth.json").write_text(elsewhere.read_text())  # by name in the folder: used
    assert "simulator truth" in render(d)


@pytest.mark.parametrize("change", [
    lambda s: s.update(mass=[]), lambda s: s.update(estimates="x"), lambda s: s["trip"].update(duration_s="abc"),
    lambda s: s.update(warnings=[1]), lambda s: s.pop("trip"), lambda s: s.update(terrain={"segments": "many"}),
    lambda s: next(iter(s["estimates"].values())).update(quantity=7), lambda s: s.clear(),
])
def test_a_wrong_shaped_summary_is_exit_3_naming_the_field(outputs, tmp_path, capsys, change):
    from vehest_cli.cli import main

    d = tmp_path / "o"
    shutil.copytree(outputs["ride/mixed_ride.blf"], d)
    summ = json.loads((d / "summary.json").read_text())
    change(summ)
    (d / "summary.json").write_text(json.dumps(summ))
    before = (d / "report.html").read_bytes()
    with pytest.raises(SystemExit) as exc:
        main(["report", str(d)])
    err = capsys.readouterr().err
    assert exc.value.code == 3 and "summary.json" in err and "Traceback" not in err
    assert (d / "report.html").read_bytes() == before


# -- reading the page right (issue 18) ------------------------------------------------------------

def _text(html_text: str) -> str:
    import html as _h
    import re

    return _h.unescape(re.sub(r"<[^>]+>", " ", re.sub(r'src="data:[^"]*"', "", html_text)))


def test_the_headline_says_its_interval_and_the_why_box_the_agreement(outputs, tmp_path):
    from vehest_cli.report.html import render

    d = outputs["ride/mixed_ride.blf"]
    summ = json.loads((d / "summary.json").read_text())
    text = _text((d / "report.html").read_text())
    lo, hi = summ["mass"]["interval_95_kg"]
    assert f"{summ['mass']['total_kg']:.0f} kg, 95 % interval {lo:.0f}-{hi:.0f} kg" in text
    assert "95 % half-width, 1.96 standard deviations" in text and "std kg (1 sigma)" in text
    pick = next(m["estimator"] for m in summ["mass"]["methods"] if m["method"] == "suspension")
    assert f"{pick} speaks for the suspension" in text
    assert f"vehest {summ['config']['vehest_version']}" in text and "steps that ran" in text
    # two sprung estimators made to disagree beyond their intervals: the box says so, by name
    o = tmp_path / "o"
    shutil.copytree(d, o)
    est = summ["estimates"]
    est["rls"].update(value_kg=900.0, std_kg=5.0)
    est["ekf"].update(std_kg=5.0)
    (o / "summary.json").write_text(json.dumps(summ))
    text = _text(render(o))
    assert "they disagree beyond their intervals" in text and "rls and ekf" in text


def test_the_terrain_is_compared_with_the_simulators_truth(outputs):
    d = outputs["ride/mixed_ride.blf"]
    truth = json.loads((REPO / "sample_logs" / "ride" / "truth.json").read_text())
    copied = json.loads((d / "truth.json").read_text())
    assert [s["label"] for s in copied["terrain_segments"]] == [s["label"] for s in truth["terrain_segments"]]
    rows = list(csv.DictReader(open(d / "terrain.csv")))
    # the agreement, recomputed here from terrain.csv and the simulator's own truth file
    n = ok = 0
    for r in rows:
        x0, x1 = float(r["x_start_m"]), float(r["x_end_m"])
        lab = next((s["label"] for s in truth["terrain_segments"] if s["x_start_m"] <= x0 and x1 <= s["x_end_m"]), None)
        if lab is None or r["reason"] in ("gap", "speed"):
            continue
        n += 1
        ok += r["label"] == lab
    assert f"{100 * ok / n:.0f} % of {n} segments correct" in _text((d / "report.html").read_text())


def test_the_selection_rules_are_named_in_words(outputs):
    text = _text((outputs["commute/commute.blf"] / "report.html").read_text())
    assert "selection rules" in text and "grade_unstable: grade changing too fast" in text
