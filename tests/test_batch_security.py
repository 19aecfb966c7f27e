"""`vehest batch` stays inside its output folder and survives faults (issue 14): a planted lock
link or hard link, a linked vehicle folder, path-made vehicle ids, stale work folders of
killed runs, a full disk (injected ENOSPC, and a real small tmpfs where mounting is allowed),
a read-only output, and a main process killed under ``-j 2``."""

from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import pytest

from .conftest import DEFAULT_CONFIG, REPO

DEMO = REPO / "sample_logs" / "demo_drive.blf"


def _config(tmp_path, report: str = "none"):
    """The default config with one quick estimator (these tests are about files, not numbers);
    no report.html unless ``report`` (the pages have their own tests, test_report.py)."""
    import yaml

    cfg = yaml.safe_load(DEFAULT_CONFIG.read_text())
    cfg["sources"]["dbc"] = [str(REPO / "configs" / "vehest_demo.dbc")]
    cfg["pipeline"] = [{"rls": {}}]
    cfg["outputs"] = {"report": report}
    p = tmp_path / "quick.yaml"
    p.write_text(yaml.safe_dump(cfg))
    return p


def _fleet(tmp_path, n: int = 2):
    d = tmp_path / "fleet"
    for i in range(n):
        (d / f"VAN{i:02d}").mkdir(parents=True)
        shutil.copy(DEMO, d / f"VAN{i:02d}" / "morning.blf")
    return d


def _batch(*args):
    from vehest_cli.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["-q", "batch", *map(str, args)])
    return exc.value.code


def _all_files(root):
    return {p for p in root.rglob("*")}


def test_a_planted_lock_link_is_refused_and_its_target_untouched(tmp_path, capsys):
    fleet, cfg, out = _fleet(tmp_path, 1), _config(tmp_path), tmp_path / "out"
    out.mkdir()
    victim = tmp_path / "passwd"
    victim.write_text("root:x:0:0\n")
    (out / ".vehest-batch.lock").symlink_to(victim)
    assert _batch(fleet, "-c", cfg, "-o", out) == 5
    assert victim.read_text() == "root:x:0:0\n" and "symbolic link" in capsys.readouterr().err
    (out / ".vehest-batch.lock").unlink()
    os.link(victim, out / ".vehest-batch.lock")  # a hard link: the same file under another name
    assert _batch(fleet, "-c", cfg, "-o", out) == 5
    assert victim.read_text() == "root:x:0:0\n" and "hard-linked" in capsys.readouterr().err


def test_a_linked_vehicle_folder_is_never_written_through(tmp_path):
    fleet, cfg, out = _fleet(tmp_path), _config(tmp_path), tmp_path / "out"
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    out.mkdir()
    (out / "VAN00").symlink_to(elsewhere, target_is_directory=True)
    assert _batch(fleet, "-c", cfg, "-o", out) == 1  # that trip failed; the other ran
    assert not list(elsewhere.iterdir())
    man = json.loads((out / "manifest.json").read_text())["trips"]
    assert man["VAN00/morning"]["status"] == "failed" and "symbolic link" in man["VAN00/morning"]["error"]
    assert man["VAN01/morning"]["status"] == "ok"


def test_vehicle_ids_taken_from_paths_stay_one_folder_inside_out(tmp_path):
    fleet, cfg, out = _fleet(tmp_path, 1), _config(tmp_path), tmp_path / "out"
    # a pattern that captures separators and dots: the id must still be one safe component
    assert _batch(fleet, "-c", cfg, "-o", out, "--vehicle-pattern", r"(?P<vehicle>.*)/morning") == 0
    for p in _all_files(tmp_path / "out"):
        assert os.path.realpath(p).startswith(os.path.realpath(out) + os.sep)
    vehicles = [p.name for p in out.iterdir() if p.is_dir() and not p.name.startswith(".")]
    assert len(vehicles) == 1 and "/" not in vehicles[0] and ".." not in vehicles[0]


def test_stale_work_folders_of_killed_runs_are_removed_at_the_next_run(tmp_path):
    fleet, cfg, out = _fleet(tmp_path, 1), _config(tmp_path), tmp_path / "out"
    stale = out / ".tmp" / "VAN00__morning__deadbeef"
    stale.mkdir(parents=True)
    (stale / "traces.csv").write_text("t\n")
    assert _batch(fleet, "-c", cfg, "-o", out) == 0
    assert not stale.exists()
    log = [json.loads(x) for x in (out / "batch.log.jsonl").read_text().splitlines()]
    assert log[0]["stale_work_folders_removed"] == 1


def _enospc_for(monkeypatch, name: str):
    """Make every atomic write of a file called ``name`` fail as a full disk would, after
    writing part of it."""
    from vehest_cli.io import tripfile

    real = tripfile.atomic_write_bytes

    def faulty(path, writer):
        if os.path.basename(str(path)) != name:
            return real(path, writer)

        def half(tmp):
            with open(tmp, "wb") as f:
                f.write(b"PAR1 partial")
            raise OSError(errno.ENOSPC, "No space left on device", str(tmp))

        return real(path, half)

    monkeypatch.setattr(tripfile, "atomic_write_bytes", faulty)
    for mod in ("vehest_cli.report.html", "vehest_cli.report.outputs", "vehest_cli.batch.fleet",
                "vehest_cli.batch.manifest"):
        monkeypatch.setattr(sys.modules[mod], "atomic_write_bytes", faulty, raising=False)


def test_a_report_that_cannot_be_written_fails_the_trip_and_the_rerun_redoes_it(tmp_path, monkeypatch):
    import vehest_cli.batch.fleet  # noqa: F401 - loaded, so the fault reaches it
    import vehest_cli.batch.manifest  # noqa: F401
    import vehest_cli.report.html  # noqa: F401
    import vehest_cli.report.outputs  # noqa: F401

    fleet, cfg, out = _fleet(tmp_path, 1), _config(tmp_path, "interactive"), tmp_path / "out"
    with monkeypatch.context() as m:
        _enospc_for(m, "report.html")
        assert _batch(fleet, "-c", cfg, "-o", out) == 1
    entry = json.loads((out / "manifest.json").read_text())["trips"]["VAN00/morning"]
    assert entry["status"] == "failed" and "No space left" in entry["error"] and "report.html" in entry["error"]
    assert not (out / "VAN00" / "morning").exists()
    assert _batch(fleet, "-c", cfg, "-o", out) == 0  # space again: redone, not skipped
    entry = json.loads((out / "manifest.json").read_text())["trips"]["VAN00/morning"]
    assert entry["status"] == "ok" and "report.html" in entry["outputs"]
    from vehest_cli.batch.manifest import Manifest

    key, trip = "VAN00/morning", out / "VAN00" / "morning"
    e = Manifest(out).trips[key]
    assert Manifest(out).is_done(key, e["log_sha256"], e["config_sha256"], trip)
    (trip / "report.html").write_text("cut")  # damaged since: not done any more
    assert not Manifest(out).is_done(key, e["log_sha256"], e["config_sha256"], trip)


def test_a_fleet_table_that_cannot_be_written_keeps_the_old_one(tmp_path, monkeypatch, capsys):
    import vehest_cli.batch.fleet  # noqa: F401

    fleet, cfg, out = _fleet(tmp_path, 1), _config(tmp_path), tmp_path / "out"
    assert _batch(fleet, "-c", cfg, "-o", out) == 0
    before = (out / "fleet.parquet").read_bytes()
    shutil.copy(DEMO, fleet / "VAN00" / "evening.blf")
    with monkeypatch.context() as m:
        _enospc_for(m, "fleet.parquet")
        assert _batch(fleet, "-c", cfg, "-o", out) == 5
    err = capsys.readouterr().err
    assert "fleet.parquet" in err and "No space left" in err and "Traceback" not in err
    assert (out / "fleet.parquet").read_bytes() == before
    assert not [p for p in out.iterdir() if p.name.startswith(".fleet.parquet")]  # no partial file left


def test_a_read_only_output_is_a_clean_exit_5(tmp_path, monkeypatch, capsys):
    from vehest_cli.cli import main
    from vehest_cli.io import tripfile

    def read_only(*_a, **_k):
        raise OSError(errno.EROFS, "Read-only file system", str(tmp_path / "o"))

    monkeypatch.setattr(tripfile.tempfile, "mkstemp", read_only)
    with pytest.raises(SystemExit) as exc:
        main(["-q", "estimate", str(DEMO), "-c", str(_config(tmp_path)), "-o", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert exc.value.code == 5 and "Read-only file system" in err and "Traceback" not in err


def _mount_tmpfs(path, size: str) -> bool:
    path.mkdir(parents=True, exist_ok=True)
    if os.geteuid() != 0 or shutil.which("mount") is None:
        return False
    return subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                          capture_output=True).returncode == 0


def test_a_real_full_disk_leaves_complete_trips_or_none(tmp_path):
    """A tmpfs with room for about half of the outputs (the issue saw failures at 40k-600k):
    every trip the manifest calls ok has all its outputs at their sizes; after more space, a
    rerun completes the others."""
    fleet, cfg = _fleet(tmp_path, 3), _config(tmp_path)
    probe = tmp_path / "probe"
    assert _batch(fleet, "-c", cfg, "-o", probe) == 0
    need = sum(p.stat().st_size for p in probe.rglob("*") if p.is_file())
    out = tmp_path / "small"
    if not _mount_tmpfs(out, f"{max(64, int(0.55 * need) >> 10)}k"):  # room for about half of it
        pytest.skip("cannot mount a tmpfs here (not root, or no CAP_SYS_ADMIN): the injected-ENOSPC tests cover it")
    try:
        r = subprocess.run([sys.executable, "-m", "vehest_cli.cli", "-q", "batch", str(fleet), "-c", str(cfg),
                            "-o", str(out)], capture_output=True, text=True, timeout=600)
        assert r.returncode in (1, 5) and "Traceback" not in r.stderr and "internal error" not in r.stderr, r.stderr
        from vehest_cli.batch.manifest import Manifest

        man = Manifest(out)
        for key, e in man.trips.items():
            if e.get("status") == "ok":
                for name, size in e["outputs"].items():
                    assert (out / key / name).stat().st_size == size
        subprocess.run(["mount", "-o", "remount,size=64m", str(out)], check=True)
        r = subprocess.run([sys.executable, "-m", "vehest_cli.cli", "-q", "batch", str(fleet), "-c", str(cfg),
                            "-o", str(out)], capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stderr
        man = Manifest(out)
        assert sorted(man.trips) == [f"VAN{i:02d}/morning" for i in range(3)]
        assert all(e["status"] == "ok" for e in man.trips.values())
        assert not list((out / ".tmp").iterdir()) if (out / ".tmp").exists() else True
    finally:
        subprocess.run(["umount", str(out)], capture_output=True)


def _children(pid: int) -> list[int]:
    out = []
    for task in os.listdir(f"/proc/{pid}/task"):
        try:
            out += [int(c) for c in open(f"/proc/{pid}/task/{task}/children").read().split()]
        except OSError:
            pass
    return out


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not os.path.exists("/proc/self/task"), reason="needs Linux /proc")
def test_killing_only_the_main_process_frees_the_lock_and_the_workers_die(tmp_path):
    fleet, cfg, out = _fleet(tmp_path, 4), _config(tmp_path), tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "vehest_cli.cli", "-q", "batch", str(fleet), "-c", str(cfg),
                             "-o", str(out), "-j", "2"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.time() + 120
    while time.time() < deadline and not ((out / ".tmp").is_dir() and list((out / ".tmp").iterdir())):
        time.sleep(0.05)  # until a worker is writing a trip
    workers = _children(proc.pid)
    assert workers, "no worker processes seen"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    deadline = time.time() + 10
    while time.time() < deadline and any(_alive(w) for w in workers):
        time.sleep(0.05)
    assert not any(_alive(w) for w in workers), "pool workers outlived the killed main process"
    r = subprocess.run([sys.executable, "-m", "vehest_cli.cli", "-q", "batch", str(fleet), "-c", str(cfg), "-o",
                        str(out)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr  # not 4: nothing holds the lock
