"""The Python API (issue 18) against the commands it stands for: the same table as
``vehest ingest`` read back by pandas, the same summary as ``vehest estimate``, DataFrames in,
bad DataFrames refused, and a hostile source name escaped in the notebook view."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from vehest_cli import api
from vehest_cli.errors import ConfigError

from .conftest import DEFAULT_CONFIG, REPO, run_cli

DEMO = REPO / "sample_logs" / "demo_drive.blf"


def test_read_log_is_the_table_ingest_writes(tmp_path, capsys):
    code, _, err = run_cli(capsys, "ingest", DEMO, "-c", DEFAULT_CONFIG, "-o", tmp_path / "t.parquet")
    assert code == 0, err
    ref = pd.read_parquet(tmp_path / "t.parquet")  # pandas' own reader, not vehest's
    df = api.read_log(DEMO, config=DEFAULT_CONFIG)
    assert list(df.columns) == list(ref.columns)
    pd.testing.assert_frame_equal(df, ref, check_dtype=False)
    assert df.attrs["units"]["speed"] == "m/s" and df.attrs["vehest"]["source"].endswith("demo_drive.blf")


@pytest.fixture(scope="module")
def demo_result():
    return api.estimate(DEMO, config=DEFAULT_CONFIG)


def test_estimate_gives_the_commands_summary(demo_result, tmp_path, capsys):
    code, _, err = run_cli(capsys, "estimate", DEMO, "-c", DEFAULT_CONFIG, "-o", tmp_path / "o")
    assert code == 0, err
    ref = json.loads((tmp_path / "o" / "summary.json").read_text())
    res = demo_result
    for k in ("estimates", "mass", "trip", "terrain", "data_quality"):
        assert res.summary[k] == ref[k], k
    assert res.mass_kg == ref["mass"]["total_kg"]
    traces = pd.read_csv(tmp_path / "o" / "traces.csv")
    last = res.traces.groupby("estimator").tail(1).set_index("estimator")["value"]
    ref_last = traces.groupby("estimator").tail(1).set_index("estimator")["value"]
    np.testing.assert_allclose(last.sort_index(), ref_last.sort_index(), rtol=1e-5)
    files = res.write(tmp_path / "again")
    assert (tmp_path / "again" / "summary.json") in files and (tmp_path / "again" / "report.html").is_file()


def test_a_dataframe_with_a_datetime_index_goes_in_and_one_without_time_is_refused(demo_result):
    df = api.read_log(DEMO, config=DEFAULT_CONFIG)
    stamped = df.set_index(pd.Timestamp("2026-01-01") + pd.to_timedelta(df["t"], unit="s")).drop(columns="t")
    stamped.attrs = df.attrs
    b = api.estimate(stamped)
    assert b.summary["estimates"] == demo_result.summary["estimates"]  # the same table as the log's
    with pytest.raises(ConfigError, match="needs a 't' column"):
        api.estimate(df.drop(columns="t").reset_index(drop=True))
    shuffled = df.sample(frac=1.0, random_state=0)
    with pytest.raises(ConfigError, match="increase strictly"):
        api.estimate(shuffled)


def test_the_notebook_view_escapes_what_came_from_the_file(demo_result):
    import copy

    summ = copy.deepcopy(demo_result.summary)
    summ["trip"]["source"] = "<script>alert(1)</script>.blf"
    summ["warnings"].append("<img src=x onerror=alert(2)>")
    view = api.result_html(summ)
    assert "<script>" not in view and "&lt;script&gt;" in view and "<img" not in view
    assert "95 % interval" in view


def test_simulate_a_mapping_then_classify_it(tmp_path):
    scenario = {"name": "lap", "vehicle": {"preset": "altima"},
                "route": [{"terrain": "smooth_asphalt", "length_m": 300, "speed_kmh": 50},
                          {"terrain": "gravel", "length_m": 300, "speed_kmh": 40}], "formats": ["blf"]}
    files = api.simulate(scenario, tmp_path, seed=2)
    log = next(f for f in files if f.suffix == ".blf")
    truth = json.loads(next(f for f in files if f.name.endswith("truth.json")).read_text())
    seg = api.classify(log, config=DEFAULT_CONFIG)
    assert set(seg.columns) >= {"t_start", "label", "probability", "reason"} and seg.attrs["summary"]["segments"]
    for s in truth["terrain_segments"]:  # most of each stretch gets its own label
        inside = seg[(seg.t_start >= s["t_start_front"]) & (seg.t_end <= s["t_end_front"])]
        assert (inside.label == s["label"]).mean() > 0.5, s["label"]
