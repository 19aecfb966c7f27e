"""What a batch finds (issue 15): files that are not logs are reported by type (summary line,
batch.log.jsonl, fleet.parquet ``status=unsupported``), a folder with nothing to process is an
error, ``file://`` globs work, and same-named logs of two formats get two trip folders."""

from __future__ import annotations

import json
import shutil

import pytest

from .conftest import REPO
from .test_batch_security import _config

SAMPLES = REPO / "sample_logs"


def _batch(capsys, *args):
    from vehest_cli.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["-q", "batch", *map(str, args)])
    out = capsys.readouterr()
    return exc.value.code, out.out, out.err


def test_files_that_are_not_logs_are_reported_by_type(tmp_path, capsys):
    import pandas as pd

    d = tmp_path / "fleet" / "VAN01"
    d.mkdir(parents=True)
    shutil.copy(SAMPLES / "demo_drive.blf", d / "morning.blf")
    for name in ("notes.txt", "todo.txt", "photo.jpg"):
        (d / name).write_text("x")
    (d / ".DS_Store").write_text("x")  # hidden: not looked at
    code, out, err = _batch(capsys, tmp_path / "fleet", "-c", _config(tmp_path), "-o", tmp_path / "out")
    assert code == 0 and "3 not logs (2 .txt, 1 .jpg)" in out
    fleet = pd.read_parquet(tmp_path / "out" / "fleet.parquet")
    assert sorted(fleet.loc[fleet.status == "unsupported", "trip"]) == ["notes.txt", "photo.jpg", "todo.txt"]
    assert (fleet.status == "ok").sum() == 1
    events = [json.loads(x) for x in (tmp_path / "out" / "batch.log.jsonl").read_text().splitlines()]
    assert any(e["event"] == "unsupported" and e["by_type"] == {".txt": 2, ".jpg": 1} for e in events)


def test_a_folder_with_nothing_to_process_is_an_error_naming_what_it_holds(tmp_path, capsys):
    d = tmp_path / "fleet"
    d.mkdir()
    for name in ("a.csv", "b.csv", "c.pdf"):
        (d / name).write_text("x")
    code, _, err = _batch(capsys, d, "-c", _config(tmp_path), "-o", tmp_path / "out")
    assert code == 3 and "nothing to process" in err and "2 .csv" in err and ".mf4" in err
    assert not (tmp_path / "out" / "fleet.parquet").exists()


def test_a_file_url_glob_finds_its_logs(tmp_path, capsys):
    d = tmp_path / "fleet" / "VAN01"
    d.mkdir(parents=True)
    shutil.copy(SAMPLES / "demo_drive.blf", d / "morning.blf")
    code, out, _ = _batch(capsys, f"file://{tmp_path}/fleet/*/*.blf", "-c", _config(tmp_path), "-o",
                          tmp_path / "out", "--dry-run")
    assert code == 0 and "run" in out and "VAN01/morning" in out


def test_same_named_logs_in_two_formats_get_two_trip_folders_and_dry_run_says_so(tmp_path, capsys):
    d = tmp_path / "fleet" / "VAN01"
    d.mkdir(parents=True)
    shutil.copy(SAMPLES / "demo_drive.blf", d / "demo_drive.blf")
    shutil.copy(SAMPLES / "demo_drive.mcap", d / "demo_drive.mcap")
    cfg = _config(tmp_path)
    code, out, _ = _batch(capsys, tmp_path / "fleet", "-c", cfg, "-o", tmp_path / "out", "--dry-run")
    assert code == 0 and "VAN01/demo_drive_blf" in out and "VAN01/demo_drive_mcap" in out
    code, out, err = _batch(capsys, tmp_path / "fleet", "-c", cfg, "-o", tmp_path / "out")
    assert code == 0, err
    assert (tmp_path / "out" / "VAN01" / "demo_drive_blf" / "summary.json").is_file()
    assert (tmp_path / "out" / "VAN01" / "demo_drive_mcap" / "summary.json").is_file()
