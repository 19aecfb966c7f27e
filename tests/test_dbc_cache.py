"""The DBC plan cache: cached plans decode exactly as the ones cantools gives, a cached load
needs no cantools, and a tampered, foreign or stale cache file is never trusted."""

from __future__ import annotations

import json
import logging
import subprocess
import sys

import numpy as np
import pytest

from vehest_cli.io.dbc import DbcDecoder, load_databases
from vehest_cli.io.dbc_cache import FORMAT, cache_dir, load_plans
from vehest_cli.io.frames import FrameBatch

from .conftest import DEMO_DBC, REPO, realdata


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("VEHEST_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache" / "dbc"


def _random_frames(decoder: DbcDecoder, n: int = 400, seed: int = 0) -> FrameBatch:
    rng = np.random.default_rng(seed)
    plans = list(decoder.plans.values())
    pick = rng.integers(0, len(plans), n)
    ids = np.array([plans[i].frame_id for i in pick], np.uint32)
    ext = np.array([plans[i].extended for i in pick])
    lengths = np.array([min(max(plans[i].length, 1), 64) for i in pick], np.uint8)
    data = rng.integers(0, 256, (n, 64), dtype=np.uint8)
    return FrameBatch(t_ns=np.arange(n, dtype=np.int64) * 1000, can_id=ids, extended=ext,
                      bus=np.ones(n, np.uint16), length=lengths, fd=lengths > 8, data=data)


def _decoded(databases, batch) -> dict:
    d = DbcDecoder(databases, keep=True)
    d.feed(batch)
    return {k: dict(m.values) for k, m in d.result().items()}


def _dbcs():
    dbcs = [DEMO_DBC, REPO / "configs" / "j1939-truck.dbc"]
    try:
        dbcs += [p for p in sorted(realdata("opendbc", "opendbc", "dbc").glob("*.dbc"))
                 if 3_000 < p.stat().st_size < 60_000][:8]  # small enough to parse three times
        dbcs += [realdata("css-electronics", "dbc_files", "CSS-Electronics-SAE-J1939-DEMO.dbc")]
    except pytest.skip.Exception:
        pass
    return dbcs


def test_cached_plans_decode_as_cantools_plans(cache):
    for dbc in _dbcs():
        try:
            fresh = load_databases([dbc])
        except Exception:
            continue  # a DBC cantools cannot read: load_plans' own test below
        first = load_plans([dbc])  # parses and writes the cache
        second = load_plans([dbc])  # reads it
        assert len(list(cache.glob("*.json"))) >= 1
        ref = DbcDecoder(fresh)
        if not ref.plans:
            continue
        batch = _random_frames(ref, seed=len(dbc.name))
        want = _decoded(fresh, batch)
        for plans in (first, second):
            got = _decoded(plans, batch)
            assert got.keys() == want.keys(), dbc.name
            for k in want:
                for s in want[k]:
                    np.testing.assert_array_equal(got[k][s], want[k][s], err_msg=f"{dbc.name} {k} {s}")
        assert DbcDecoder(second).j1939 == DbcDecoder(fresh).j1939


def test_a_cached_load_does_not_import_cantools(cache):
    load_plans([DEMO_DBC])
    code = ("import sys; from vehest_cli.io.dbc_cache import load_plans; p = load_plans([sys.argv[1]]); "
            "print(len(p[0].messages), 'cantools' in sys.modules, 'can' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code, str(DEMO_DBC)], capture_output=True, text=True, check=True,
                         env={**__import__("os").environ, "VEHEST_CACHE_DIR": str(cache.parent)}).stdout.split()
    assert out[1:] == ["False", "False"] and int(out[0]) == len(load_databases([DEMO_DBC])[0].messages)


@pytest.mark.parametrize("tamper", ["garbage", "huge_offset", "wrong_type", "other_format"])
def test_a_tampered_cache_file_is_ignored_and_rewritten(cache, tamper):
    load_plans([DEMO_DBC])
    [entry] = cache.glob("*.json")
    doc = json.loads(entry.read_text())
    if tamper == "garbage":
        entry.write_text("{not json")
    else:
        sig = doc["messages"][0]["signals"][0]
        if tamper == "huge_offset":
            sig["byte0"] = 10 ** 9  # would size a padded payload array of 10^9 bytes a frame
        elif tamper == "wrong_type":
            sig["scale"] = "__import__('os').system('x')"
        else:
            doc["format"] = FORMAT + 1
        entry.write_text(json.dumps(doc))
    plans = load_plans([DEMO_DBC])
    ref = load_databases([DEMO_DBC])
    batch = _random_frames(DbcDecoder(ref))
    want, got = _decoded(ref, batch), _decoded(plans, batch)
    for k in want:
        for s in want[k]:
            np.testing.assert_array_equal(got[k][s], want[k][s])
    if tamper != "other_format":  # rewritten from the DBC (another format's file is left alone)
        assert json.loads(entry.read_text())["messages"][0]["signals"][0]["byte0"] < 64


def test_an_edited_dbc_is_parsed_again(cache, tmp_path):
    dbc = tmp_path / "x.dbc"
    dbc.write_text(DEMO_DBC.read_text())
    before = {m.name for m in load_plans([dbc])[0].messages}
    dbc.write_text(DEMO_DBC.read_text().replace("BO_ 128 ", "BO_ 129 ", 1))
    after = load_plans([dbc])[0].messages
    assert {m.name for m in after} == before and len(list(cache.glob("*.json"))) == 2
    assert 129 in {m.frame_id for m in after} and 128 not in {m.frame_id for m in after}


def test_no_cache_dir_or_a_read_only_one_still_loads(tmp_path, monkeypatch):
    monkeypatch.setenv("VEHEST_CACHE_DIR", "")
    assert cache_dir() is None and load_plans([DEMO_DBC])[0].messages
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    monkeypatch.setenv("VEHEST_CACHE_DIR", str(ro))
    try:
        assert load_plans([DEMO_DBC])[0].messages
    finally:
        ro.chmod(0o700)


def test_a_signal_outside_any_frame_is_dropped_with_a_warning_cached_or_not(cache, tmp_path, caplog):
    dbc = tmp_path / "far.dbc"
    dbc.write_text('VERSION ""\n\nBS_:\n\nBU_: ECU\n\nBO_ 256 M: 8 ECU\n'
                   ' SG_ near : 0|8@1+ (1,0) [0|255] "" ECU\n'
                   ' SG_ far : 4000|16@1+ (1,0) [0|65535] "" ECU\n')
    caplog.set_level(logging.WARNING)  # (an earlier `vehest -q` in this worker raised the root's level)
    for _ in range(2):  # parsed, then from the cache: the warning both times
        caplog.clear()
        [plans] = load_plans([dbc])
        assert [s.name for s in plans.messages[0].signals] == ["near"]
        assert any("M.far" in r.getMessage() and "outside any CAN frame" in r.getMessage() for r in caplog.records)
