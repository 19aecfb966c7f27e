"""What the commands print (issue 18): the estimates table within 100 columns with whole
intervals, one warning style, --log-json lines for cron, and a trip table estimated with the
config it was ingested with."""

from __future__ import annotations

import json
import re
import shutil

import pytest

from .conftest import DEFAULT_CONFIG, REPO, run_cli

DEMO = REPO / "sample_logs" / "demo_drive.blf"


def _main(capsys, *args):
    return run_cli(capsys, *args, quiet=False)


@pytest.fixture(scope="module")
def demo_table(tmp_path_factory):
    """The demo drive as a parquet trip table, ingested with the default config (from
    another folder, so no vehest.yaml or built-in lookup can stand in for the table's own)."""
    from vehest_cli.config import load_config
    from vehest_cli.io.ingest import ingest_log
    from vehest_cli.io.tripfile import write_trip

    d = tmp_path_factory.mktemp("table")
    write_trip(ingest_log(DEMO, load_config(DEFAULT_CONFIG), []), d / "demo.parquet")
    return d / "demo.parquet"


def test_the_estimates_table_fits_100_columns_and_never_cuts_an_interval(tmp_path, capsys):
    code, out, _ = _main(capsys, "-q", "estimate", DEMO, "-c", DEFAULT_CONFIG, "-o", tmp_path / "o")
    assert code == 0
    summ = json.loads((tmp_path / "o" / "summary.json").read_text())
    lines = out.splitlines()
    table = [ln for ln in lines if ln.split() and ln.split()[0] in summ["estimates"]]
    assert len(table) == len(summ["estimates"])
    for ln in lines[:-1]:  # the last line lists the files written, which wraps as the shell likes
        assert len(ln) <= 100, ln
    for ln in table:
        name = ln.split()[0]
        e = summ["estimates"][name]
        if e["std_kg"] is not None:
            lo, hi = e["value_kg"] - 1.96 * e["std_kg"], e["value_kg"] + 1.96 * e["std_kg"]
            assert f"{lo:.0f}-{hi:.0f}" in ln, ln  # whole, on the estimator's own line
    lo, hi = summ["mass"]["interval_95_kg"]
    assert f"95 % interval {lo:.0f}-{hi:.0f} kg" in out


def test_warnings_have_one_style(tmp_path, capsys):
    log = tmp_path / "commute.blf"
    shutil.copy(REPO / "sample_logs" / "commute" / "commute.blf", log)
    code, _, err = _main(capsys, "estimate", log, "-c", DEFAULT_CONFIG, "-o", tmp_path / "o")
    assert code == 0 and err.strip()
    assert all(ln.startswith(("warning: ", "config: ")) for ln in err.splitlines()), err
    # one warning per reason: the four sprung estimators lack the same channels
    assert sum("skipped (optional)" in ln and "sprung-mass" in ln for ln in err.splitlines()) == 1
    code, _, err = _main(capsys, "--log-json", "estimate", tmp_path / "missing.blf", "-c", DEFAULT_CONFIG)
    (rec,) = [json.loads(ln) for ln in err.splitlines()]
    assert code == 3 and rec["level"] == "error" and rec["exit_code"] == 3 and "missing.blf" in rec["message"]


def test_a_trip_table_is_estimated_with_the_config_it_was_ingested_with(demo_table, tmp_path, monkeypatch, capsys):
    """In --log-json too: every line a JSON object (config and warnings) for cron."""
    monkeypatch.delenv("VEHEST_CONFIG", raising=False)
    monkeypatch.chdir(tmp_path)
    code, _, err = _main(capsys, "--log-json", "estimate", demo_table, "-o", tmp_path / "o")
    assert code == 0, err
    recs = [json.loads(ln) for ln in err.splitlines()]
    assert all(r["command"] == "estimate" and r["level"] in ("info", "warning") for r in recs)
    config = [r["message"] for r in recs if r["level"] == "info"]
    assert len(config) == 1 and config[0].startswith("config: demo.parquet's own config (ingested with")
    assert str(DEFAULT_CONFIG) in config[0]
    # the 100 Hz table cannot give the terrain model its band at speed: said, as a warning record
    assert any(r["level"] == "warning" and "resolves the model's band only up to" in r["message"] for r in recs)
    summ = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summ["config"]["found_by"].startswith("demo.parquet's own config")
    # the default config's pipeline ran: its order-4 PC-ML key exists
    assert "pc_ml_pitch" in summ["estimates"]


def test_the_bad_input_messages_say_where_in_json_too(capsys):
    code, _, err = _main(capsys, "--log-json", "estimate")
    (rec,) = [json.loads(ln) for ln in err.splitlines()]
    assert code == 2 and rec["level"] == "error" and re.search("LOG", rec["message"])


def test_a_library_warning_is_one_warning_line_too(tmp_path, capsys, monkeypatch):
    """``warnings.warn`` from inside a command (numpy's RuntimeWarning on a hostile value, a
    library's deprecation) prints as ``warning: ...``, and as a JSON record with --log-json,
    not as Python's ``path:line: Category: message`` and source line."""
    import warnings

    import numpy as np

    import vehest_cli.io.ingest as ingest_mod

    real = ingest_mod.ingest_log

    def warning_ingest(*args, **kwargs):
        with np.errstate(over="warn"):
            np.float64(1e308) * 10.0  # noqa: B018 - the warning is the point
        return real(*args, **kwargs)

    monkeypatch.setattr(ingest_mod, "ingest_log", warning_ingest)
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        code, _, err = _main(capsys, "ingest", DEMO, "-c", DEFAULT_CONFIG, "-o", tmp_path / "t.parquet")
        assert code == 0, err
        lines = [ln for ln in err.splitlines() if "overflow" in ln]
        assert len(lines) == 1 and lines[0].startswith("warning: overflow") and "RuntimeWarning" in lines[0], err
        code, _, err = _main(capsys, "--log-json", "ingest", DEMO, "-c", DEFAULT_CONFIG, "-o", tmp_path / "u.parquet")
    recs = [json.loads(ln) for ln in err.splitlines()]
    assert code == 0 and any(r["level"] == "warning" and r.get("category") == "RuntimeWarning" for r in recs)


def test_a_preload_that_fails_says_nothing_and_leaves_the_real_import_to_report(capfd, monkeypatch):
    """``ingest`` imports pyarrow on a thread while it reads: a module that cannot be imported
    there raises nothing out of the thread (Python would print its traceback; the command's own
    import reports it, in its style)."""
    import threading

    from vehest_cli.cli import _preload

    escaped = []
    monkeypatch.setattr(threading, "excepthook", escaped.append)
    t = _preload("vehest_no_such_module")
    t.join(timeout=10)
    out, err = capfd.readouterr()
    assert not t.is_alive() and out == "" and err == "" and escaped == []
    t = _preload("json")
    t.join(timeout=10)
    assert not t.is_alive() and "json" in __import__("sys").modules
