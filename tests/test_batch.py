"""`vehest batch`: faults beside good trips, reruns, a SIGKILL mid-run and the resume, an
overlapping run, Dask against the local pool, the fleet tables."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time

import pytest

from .conftest import DEFAULT_CONFIG, REPO

SAMPLES = REPO / "sample_logs"


def _fleet(tmp_path, n_good: int = 2):
    """Vehicle folders with good copies of the demo log and the faulty files issue 8 lists."""
    d = tmp_path / "fleet"
    for i in range(n_good):
        (d / f"VAN{i:02d}").mkdir(parents=True, exist_ok=True)
        shutil.copy(SAMPLES / "demo_drive.blf", d / f"VAN{i:02d}" / "morning.blf")
    bad = d / "VAN99"
    bad.mkdir()
    (bad / "empty.blf").write_bytes(b"")
    shutil.copy(SAMPLES / "damaged" / "demo_drive_truncated.blf", bad / "truncated.blf")
    blob = bytearray((SAMPLES / "demo_drive.blf").read_bytes())
    blob[:4] = b"XXXX"  # magic destroyed
    (bad / "corrupt.blf").write_bytes(bytes(blob))
    shutil.copy(SAMPLES / "commute" / "commute.blf", bad / "no_accel.blf")  # lacks what a strict config needs
    return d


def _strict_config(tmp_path, report: str = "none"):
    """The default config with the suspension accelerometers required, and three quick steps:
    these tests are of the batch's bookkeeping, the estimators have their own; no report.html
    unless ``report`` (the pages have their own tests, test_report.py)."""
    import yaml

    cfg = yaml.safe_load(DEFAULT_CONFIG.read_text())
    cfg["sources"]["dbc"] = [str(REPO / "configs" / "vehest_demo.dbc")]
    cfg["channels"]["accel_z_body"]["required"] = True
    cfg["pipeline"] = [p for p in cfg["pipeline"] if next(iter(p)) in ("prefilter", "rls", "ekf", "fusion")]
    cfg["outputs"] = {"report": report}
    p = tmp_path / "strict.yaml"
    p.write_text(yaml.safe_dump(cfg))
    return p


def _run(*args, check=None):
    r = subprocess.run([sys.executable, "-m", "vehest_cli.cli", "-q", *map(str, args)], capture_output=True,
                       text=True, timeout=600)
    if check is not None:
        assert r.returncode == check, r.stderr
    return r


def test_faults_beside_good_trips_are_listed_and_never_stop_the_others(tmp_path):
    import pandas as pd

    fleet, cfg, out = _fleet(tmp_path), _strict_config(tmp_path, "interactive"), tmp_path / "out"
    r = _run("batch", fleet, tmp_path / "missing.blf", "-c", cfg, "-o", out, "-j", "2", check=1)
    df = pd.read_parquet(out / "fleet.parquet")
    status = dict(zip(df["trip"], df["status"]))
    assert status["morning"] == "ok" and (df["trip"] == "morning").sum() == 2
    for bad in ("empty", "corrupt", "no_accel", "missing.blf"):
        assert status[bad] == "failed", bad
    err = dict(zip(df["trip"], df["error"]))
    assert "empty" in err["empty"] and "accel_z_body" in err["no_accel"] and "no such file" in err["missing.blf"]
    assert status["truncated"] == "ok"  # a truncated log is read as far as it goes, with a warning
    for v in ("VAN00", "VAN01"):
        assert (out / v / "morning" / "summary.json").exists() and (out / v / "morning" / "report.html").exists()
    assert not (out / "VAN99" / "empty").exists()
    assert "failed: VAN99/no_accel" in r.stderr
    events = [json.loads(line)["event"] for line in open(out / "batch.log.jsonl")]
    assert events[0] == "start" and events[-1] == "end" and events.count("failed") == 4


def test_rerun_skips_unchanged_trips_and_redoes_changed_ones(tmp_path):
    import pandas as pd

    fleet, cfg, out = _fleet(tmp_path), _strict_config(tmp_path), tmp_path / "out"
    shutil.rmtree(fleet / "VAN99")
    _run("batch", fleet, "-c", cfg, "-o", out, check=0)
    first = (out / "VAN00" / "morning" / "summary.json").read_bytes()
    trip = out / "VAN00" / "morning"
    assert not (trip / "report.html").exists() and (trip / "signals.csv").exists()  # outputs.report: none
    r = _run("batch", fleet, "-c", cfg, "-o", out, "--json", check=0)
    assert json.loads(r.stdout)["skipped"] == 2 and json.loads(r.stdout)["done"] == 0
    shutil.copy(SAMPLES / "ride" / "mixed_ride.blf", fleet / "VAN00" / "morning.blf")  # the log changed
    r = _run("batch", fleet, "-c", cfg, "-o", out, "--json", check=0)
    assert json.loads(r.stdout)["done"] == 1 and json.loads(r.stdout)["skipped"] == 1
    assert (out / "VAN00" / "morning" / "summary.json").read_bytes() != first
    dry = _run("batch", fleet, "-c", cfg, "-o", out, "--dry-run", check=0).stdout
    assert dry.count("skip (done)") == 2
    assert len(pd.read_parquet(out / "fleet.parquet")) == 2


def test_a_killed_run_leaves_only_complete_results_and_the_next_one_finishes(tmp_path):
    fleet, cfg, out = _fleet(tmp_path, n_good=4), _strict_config(tmp_path), tmp_path / "out"
    shutil.rmtree(fleet / "VAN99")
    proc = subprocess.Popen([sys.executable, "-m", "vehest_cli.cli", "-q", "batch", str(fleet), "-c", str(cfg),
                             "-o", str(out)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline:  # wait until at least one trip is recorded, then kill -9
        m = out / "manifest.json"
        if m.exists() and any(v.get("status") == "ok" for v in json.loads(m.read_text())["trips"].values()):
            break
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    manifest = json.loads((out / "manifest.json").read_text())  # parses: never half-written
    done = [k for k, v in manifest["trips"].items() if v["status"] == "ok"]
    assert 1 <= len(done) < 4
    for k in done:  # what the manifest says is done is complete
        assert {"summary.json", "traces.csv", "signals.csv"} <= {p.name for p in (out / k).iterdir()}
    for trip_dir in out.glob("VAN*/*"):  # no half-written trip folder outside .tmp
        assert (trip_dir / "summary.json").exists()
    r = _run("batch", fleet, "-c", cfg, "-o", out, "--json", check=0)
    rep = json.loads(r.stdout)
    assert rep["skipped"] == len(done) and rep["done"] == 4 - len(done)


def test_an_overlapping_run_is_refused_and_changes_nothing(tmp_path):
    from vehest_cli.batch.lock import OutputLock

    fleet, cfg, out = _fleet(tmp_path, n_good=1), _strict_config(tmp_path), tmp_path / "out"
    with OutputLock(out):
        r = _run("batch", fleet, "-c", cfg, "-o", out)
    assert r.returncode == 4 and "another vehest batch is writing here" in r.stderr
    assert not (out / "manifest.json").exists()


def test_dask_gives_the_same_results_as_the_local_pool(tmp_path):
    pytest.importorskip("distributed")
    import pandas as pd

    fleet, cfg = _fleet(tmp_path), _strict_config(tmp_path, "interactive")
    shutil.rmtree(fleet / "VAN99")
    _run("batch", fleet, "-c", cfg, "-o", tmp_path / "pool", "-j", "2", check=0)
    _run("batch", fleet, "-c", cfg, "-o", tmp_path / "dask", "-j", "2", "--dask", "local", check=0)
    for v in ("VAN00", "VAN01"):
        for name in ("summary.json", "traces.csv", "terrain.csv", "overview.csv", "report.html"):
            a, b = tmp_path / "pool" / v / "morning" / name, tmp_path / "dask" / v / "morning" / name
            if a.exists() or b.exists():
                assert a.read_bytes() == b.read_bytes(), name
    fa = pd.read_parquet(tmp_path / "pool" / "fleet.parquet").drop(columns=["seconds"])
    fb = pd.read_parquet(tmp_path / "dask" / "fleet.parquet").drop(columns=["seconds"])
    pd.testing.assert_frame_equal(fa, fb)


def test_mass_history_flags_payload_changes_and_overloads():
    import pandas as pd

    from vehest_cli.batch.fleet import fleet_frame, history_frame

    rows = [{"vehicle": "V", "trip": f"t{i}", "start": f"2026-01-0{i + 1}", "status": "ok", "total_mass_kg": m,
             "total_mass_std_kg": 10.0, "total_mass_low_kg": m - 19.6, "total_mass_high_kg": m + 19.6}
            for i, m in enumerate([1500.0, 1510.0, 1700.0, 1705.0])]
    h = history_frame(fleet_frame(rows), overload_kg=1650.0)
    assert list(h["flags"]) == ["", "", "payload_change,overload", "overload"]
    assert h["change_kg"].iloc[2] == pytest.approx(190.0)
    assert isinstance(h, pd.DataFrame)


def test_logs_from_an_fsspec_url(tmp_path):
    """Any fsspec URL: here the in-memory file system (one process, so the inline runner)."""
    import fsspec

    from vehest_cli.batch.run import BatchOptions, run_batch

    fs = fsspec.filesystem("memory")
    fs.pipe("/fleetmem/VAN07/evening.blf", (SAMPLES / "demo_drive.blf").read_bytes())
    rep = run_batch(["memory://fleetmem"], str(_strict_config(tmp_path)), tmp_path / "out", BatchOptions())
    assert rep.done == 1 and not rep.failed
    summ = json.loads((tmp_path / "out" / "VAN07" / "evening" / "summary.json").read_text())
    src = summ["trip"]["source"]  # the URL, not the local copy
    assert src.startswith("memory://") and src.endswith("fleetmem/VAN07/evening.blf")
    assert not list((tmp_path / "out" / ".tmp").glob("*.blf"))  # the local copy is gone


def test_the_local_dask_cluster_keeps_glibc_s_allocator_settings():
    """Distributed's nannies would start the workers with MALLOC_TRIM_THRESHOLD_=65536 (its
    shipped default), which made each trip 1.2x slower than on the local pool; a value the user
    configured is kept."""
    import dask
    from distributed import Client

    from vehest_cli.batch.run import TRIM_KEY, cluster_settings, local_cluster

    if "MALLOC_TRIM_THRESHOLD_" in os.environ:
        pytest.skip("MALLOC_TRIM_THRESHOLD_ is set in this environment: the workers inherit it")
    assert dask.config.get(TRIM_KEY) == 65536  # distributed's default, which the cluster drops
    with dask.config.set({TRIM_KEY: 12345}):
        assert cluster_settings() == {}  # the user's own value stays
    saved = dict(os.environ)
    try:
        cluster = local_cluster(1)
        with Client(cluster) as client:
            env = client.run(lambda: (os.environ.get("MALLOC_TRIM_THRESHOLD_"), os.environ.get("OMP_NUM_THREADS")))
        cluster.close()
    finally:
        os.environ.clear()
        os.environ.update(saved)
    assert list(env.values()) == [(None, "1")]
