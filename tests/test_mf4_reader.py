"""The MF4 bus-logging reader (issue 15) on the real CANedge files of ``../shared/realdata/
css-electronics``: frame for frame against asammdf's own channel reads, signals decoded with
the J1939 DBC against asammdf's ``extract_bus_logging``, and damaged files (cuts, flips, empty,
a finalised file cut short) handled cleanly."""

from __future__ import annotations

import logging
import signal
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vehest_cli.errors import LogFormatError, VehestError
from vehest_cli.io.formats import detect_format, open_reader
from vehest_cli.io.frames import FrameBatch

from .conftest import REALDATA

CSS = REALDATA / "css-electronics"
FILES = sorted(CSS.glob("**/*.MF4")) if CSS.is_dir() else []
J1939_DBC = CSS / "dbc_files" / "CSS-Electronics-SAE-J1939-DEMO.dbc"
pytestmark = pytest.mark.skipif(not FILES, reason="../shared/realdata/css-electronics is not on this machine")


def _ids(p: Path) -> str:
    return str(p.relative_to(CSS))


def _asammdf_frames(path: Path):
    """(t_ns, id, bytes, length) of every CAN_DataFrame record, as asammdf reads its channels."""
    from asammdf import MDF

    logging.getLogger("asammdf").setLevel(logging.CRITICAL)
    mdf = MDF(str(path))
    start = int(mdf.start_time.timestamp() * 1_000_000) * 1000
    rows = []
    for gi, g in enumerate(mdf.groups):
        idx = {c.name: i for i, c in enumerate(g.channels)}
        if not g.channel_group.cycles_nr or "CAN_DataFrame.ID" not in idx:
            continue
        get = lambda n: mdf.get(f"CAN_DataFrame.{n}", group=gi, index=idx[f"CAN_DataFrame.{n}"])  # noqa: E731
        ident, data, length = get("ID"), get("DataBytes"), get("DataLength")
        t = start + np.round(ident.timestamps * 1e9).astype(np.int64)
        rows.append((t, ident.samples.astype(np.int64) & 0x1FFFFFFF, np.asarray(data.samples), length.samples.astype(np.int64)))
    mdf.close()
    t, ident, data, length = (np.concatenate([r[k] for r in rows]) for k in range(4))
    order = np.argsort(t, kind="stable")
    return t[order], ident[order], data[order], length[order]


@pytest.mark.parametrize("path", FILES, ids=_ids)
def test_every_real_mf4_frame_for_frame_against_asammdf(path):
    assert detect_format(path) == "mf4"
    r = open_reader(path)
    got = FrameBatch.concat(list(r))
    t, ident, data, length = _asammdf_frames(path)
    assert len(got) == len(t) > 0
    np.testing.assert_array_equal(got.t_ns, t)
    np.testing.assert_array_equal(got.can_id, ident)
    np.testing.assert_array_equal(got.length, length)
    for k in range(0, len(got), max(1, len(got) // 500)):
        assert bytes(got.data[k, : got.length[k]]) == bytes(data[k][: length[k]])
    assert r.report.start_ns > 1.5e18 and not got.fd.any()


def test_j1939_signals_decoded_match_asammdfs_extract_bus_logging(tmp_path):
    from asammdf import MDF

    from vehest_cli.cli import main

    cfg = tmp_path / "j.yaml"
    cfg.write_text(f"sources:\n  dbc: [{J1939_DBC}]\n  j1939: true\n")
    checked = 0
    for path in FILES:
        mdf = MDF(str(path))
        ref = {c.name: c for c in mdf.extract_bus_logging({"CAN": [(str(J1939_DBC), 0)]}).iter_channels()}
        start = int(mdf.start_time.timestamp() * 1_000_000) * 1000
        if not ref:
            continue
        out = tmp_path / path.stem
        with pytest.raises(SystemExit) as exc:
            main(["-q", "ingest", str(path), "-c", str(cfg), "--raw", "-o", str(out)])
        assert exc.value.code == 0
        import pandas as pd

        for msg, sig in (("EEC1", "EngineSpeed"), ("CCVS1", "WheelBasedVehicleSpeed")):
            if sig not in ref:
                continue
            table = pd.read_parquet(out / f"{msg}.parquet")
            want_t = start + np.round(ref[sig].timestamps * 1e9).astype(np.int64)
            assert len(table) == len(want_t)
            np.testing.assert_array_equal(table["t_ns"].to_numpy(), want_t)
            np.testing.assert_allclose(table[sig].to_numpy(), ref[sig].samples, rtol=1e-12)
            checked += 1
    assert checked >= 2


def _unfinalised():
    return next(p for p in FILES if p.read_bytes()[:7] == b"UnFinMF" and p.stat().st_size > 1_000_000)


@pytest.mark.parametrize("frac", [0.1, 0.5, 0.97])
def test_a_cut_unfinalised_log_keeps_what_asammdf_recovers_and_warns(tmp_path, frac):
    blob = _unfinalised().read_bytes()
    p = tmp_path / "cut.mf4"
    p.write_bytes(blob[: int(len(blob) * frac)])
    r = open_reader(p)
    got = FrameBatch.concat(list(r))
    t, ident, _, _ = _asammdf_frames(p)
    assert len(got) == len(t) > 0 and np.array_equal(got.can_id, ident)
    assert r.report.truncated and any("unfinalised" in w for w in r.report.warnings)


def test_a_cut_that_leaves_a_partial_last_record_keeps_every_whole_one_and_prints_nothing(tmp_path, capfd):
    """Cut an unfinalised CANedge log at 19 points: where the cut leaves the last record's
    payload shorter than the time channel, asammdf's ``get`` refuses the whole group (and
    prints a channel dump to stdout, which spoilt ``vehest info --json``); half the cuts read
    0 frames.  Now every cut past the header keeps the frames of the whole records, equal to
    the intact file's first ones (asammdf on the intact file is the reference), with a
    warning, and stdout stays empty."""
    for path in [p for p in FILES if p.read_bytes()[:7] == b"UnFinMF"][:2]:
        blob = path.read_bytes()
        t_full, id_full, data_full, _ = _asammdf_frames(path)
        capfd.readouterr()
        for frac in np.linspace(0.1, 0.95, 18):
            p = tmp_path / "cut.mf4"
            p.write_bytes(blob[: int(len(blob) * frac)])
            r = open_reader(p)
            got = FrameBatch.concat(list(r))
            n = len(got)
            assert 0 < n <= len(t_full) and r.report.truncated, (path.name, frac)
            assert np.array_equal(got.t_ns, t_full[:n]) and np.array_equal(got.can_id, id_full[:n]), (path.name, frac)
            assert np.array_equal(got.data[:, :8], data_full[:n, :8]), (path.name, frac)
        out = capfd.readouterr().out
        assert out == "", out[:200]


def test_an_empty_or_finalised_but_cut_mf4_is_a_clean_exit_3(tmp_path):
    from asammdf import MDF

    empty = tmp_path / "empty.mf4"
    empty.write_bytes(b"")
    with pytest.raises(LogFormatError, match="empty"):
        detect_format(empty)
    fin = tmp_path / "fin.mf4"
    MDF(str(FILES[0])).save(str(fin), overwrite=True)
    cut = tmp_path / "cut.mf4"
    cut.write_bytes(fin.read_bytes()[: fin.stat().st_size // 2])
    with pytest.raises(LogFormatError, match="asammdf cannot read"):
        list(open_reader(cut))


def test_a_cut_finalised_mf4_on_the_command_line_prints_one_line_no_traceback(tmp_path, capfd):
    import gc

    from asammdf import MDF

    from vehest_cli.cli import main

    fin = tmp_path / "fin.mf4"
    MDF(str(FILES[0])).save(str(fin), overwrite=True)
    cut = tmp_path / "cut.mf4"
    cut.write_bytes(fin.read_bytes()[: fin.stat().st_size // 2])
    capfd.readouterr()
    with pytest.raises(SystemExit) as exc:
        main(["info", str(cut)])
    gc.collect()
    out, err = capfd.readouterr()
    assert exc.value.code == 3 and "asammdf cannot read" in err and "Traceback" not in err + out


@settings(max_examples=15, derandomize=True, deadline=None, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(at=st.floats(0.0, 1.0), width=st.integers(1, 32), mask=st.integers(1, 255))
def test_byte_flips_in_a_real_mf4_are_clean(tmp_path, at, width, mask):
    blob = bytearray(FILES[0].read_bytes())
    start = int((len(blob) - 1) * at)
    for k in range(start, min(start + width, len(blob))):
        blob[k] ^= mask
    p = tmp_path / "flip.mf4"
    p.write_bytes(bytes(blob))

    def alarm(*_):
        raise TimeoutError("over 20 s")

    old = signal.signal(signal.SIGALRM, alarm)
    signal.alarm(20)
    try:
        FrameBatch.concat(list(open_reader(p)))
    except VehestError:
        pass  # a documented exit code with its message
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def test_a_group_declaring_more_than_the_file_can_hold_is_skipped_with_a_warning(monkeypatch):
    """The bound on what a group may inflate to (``INFLATE_LIMIT`` x the file): lowered here so
    the real file's largest group is over it, as a hostile cycle count would be."""
    from vehest_cli.io import mf4

    path = max(FILES, key=lambda p: p.stat().st_size)
    monkeypatch.setattr(mf4, "INFLATE_FLOOR", 0)
    monkeypatch.setattr(mf4, "INFLATE_LIMIT", 0.001)
    r = open_reader(path)
    got = FrameBatch.concat(list(r))
    assert len(got) < len(_asammdf_frames(path)[0])
    assert any("more than the file can hold" in w for w in r.report.warnings)


def test_threads_reading_cut_mf4s_at_once_leave_stdout_as_it_was(tmp_path, capfd):
    """asammdf's prints go to a buffer while it reads; three threads doing that at once (a
    Dask worker's) used to restore each other's buffers: stdout ended as a dead buffer and
    the dumps leaked (3 of 3 runs without the lock)."""
    import sys
    import threading

    blob = (CSS / "LOG" / "2F6913DB" / "00000004" / "00000001.MF4").read_bytes()
    p = tmp_path / "cut.mf4"
    p.write_bytes(blob[: int(len(blob) * 0.9)])  # leaves DataBytes one record short of the time channel
    before = sys.stdout
    counts = []

    def work():
        for _ in range(5):
            counts.append(len(FrameBatch.concat(list(open_reader(p)))))

    threads = [threading.Thread(target=work) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sys.stdout is before
    assert capfd.readouterr().out == ""
    assert len(counts) == 15 and len(set(counts)) == 1 and counts[0] > 0
