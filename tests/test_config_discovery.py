"""Config discovery (issue 15): ``-c``, then ``$VEHEST_CONFIG``, then the nearest
``vehest.yaml`` to the log, then ``./vehest.yaml``, then the built-in default; the command
says which in one line and summary.json records it; the brief's own ``vehest estimate
trip.mcap`` works with no other argument."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from vehest_cli.jobs.configs import BUILTIN, find

from .conftest import REPO


@pytest.fixture
def tree(tmp_path, monkeypatch):
    monkeypatch.delenv("VEHEST_CONFIG", raising=False)
    monkeypatch.chdir(tmp_path)
    log = tmp_path / "fleet" / "van1" / "2026" / "trip.blf"
    log.parent.mkdir(parents=True)
    log.write_bytes(b"")
    return tmp_path, log


def test_the_order_is_c_then_env_then_nearest_then_cwd_then_builtin(tree, monkeypatch):
    root, log = tree
    assert find(None, log) == (BUILTIN, "the built-in default")
    (root / "vehest.yaml").write_text("{}\n")
    assert find(None, log)[0] == root / "vehest.yaml"  # ./vehest.yaml (also an ancestor here)
    (root / "fleet" / "vehest.yaml").write_text("{}\n")
    assert find(None, log)[0] == root / "fleet" / "vehest.yaml"
    (root / "fleet" / "van1" / "vehest.yaml").write_text("{}\n")
    path, how = find(None, log)
    assert path == root / "fleet" / "van1" / "vehest.yaml" and "nearest" in how
    monkeypatch.setenv("VEHEST_CONFIG", str(root / "env.yaml"))
    assert find(None, log) == (root / "env.yaml", "$VEHEST_CONFIG")
    assert find("given.yaml", log) == (Path("given.yaml"), "-c")


def test_a_cwd_config_is_used_when_the_log_has_none_near(tmp_path, monkeypatch):
    monkeypatch.delenv("VEHEST_CONFIG", raising=False)
    work, logs = tmp_path / "work", tmp_path / "logs"
    work.mkdir()
    logs.mkdir()
    (work / "vehest.yaml").write_text("{}\n")
    monkeypatch.chdir(work)
    assert find(None, logs / "t.blf") == (work / "vehest.yaml", "./vehest.yaml")


def test_estimate_an_mcap_with_no_other_argument_says_its_config_and_records_it(tmp_path, monkeypatch, capsys):
    from vehest_cli.cli import main

    monkeypatch.delenv("VEHEST_CONFIG", raising=False)
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exc:
        main(["estimate", str(REPO / "sample_logs" / "demo_drive.mcap")])
    out = capsys.readouterr()
    assert exc.value.code == 0 and "fused" in out.out and "total mass" in out.out
    assert f"config: {BUILTIN} (the built-in default)" in out.err
    summ = json.loads((tmp_path / "out" / "demo_drive" / "summary.json").read_text())
    assert {k: summ["config"][k] for k in ("path", "found_by")} == {"path": str(BUILTIN), "found_by": "the built-in default"}
    from vehest_cli import __version__

    assert summ["config"]["vehest_version"] == __version__ and "fusion" in summ["config"]["pipeline"]
