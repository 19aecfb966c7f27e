"""The reader contract (``io/reader.py``), for every reader in the registry: the same frames,
counts and topics from a path, a binary file object and an fsspec ``memory://`` URL; a sniff
that knows its own files and no other's; suffixes that lead back to the reader."""

from __future__ import annotations

import io

import numpy as np
import pytest

from vehest_cli.io.formats import READERS, SUFFIXES, detect_format, open_reader
from vehest_cli.io.frames import FrameBatch
from vehest_cli.io.reader import Reader, ReaderOptions


def _read(source):
    r = open_reader(source, ReaderOptions())
    r.prepare(None)
    frames = FrameBatch.concat(list(r))
    return r, frames


def _same(a: FrameBatch, b: FrameBatch) -> None:
    assert len(a) == len(b) > 0
    for name in ("t_ns", "can_id", "extended", "bus", "length", "fd", "data"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


@pytest.mark.parametrize("fmt", sorted(READERS))
def test_every_reader_gives_the_same_frames_from_a_path_a_file_object_and_a_url(fmt, demo_logs):
    import fsspec

    if fmt not in demo_logs:
        pytest.skip(f"no {fmt} log on this machine (../shared/realdata)")
    path = demo_logs[fmt]
    ref, frames = _read(path)
    assert isinstance(ref, Reader) and ref.format == fmt
    blob = path.read_bytes()
    fs = fsspec.filesystem("memory")
    url = f"memory://contract/{path.name}"
    fs.pipe(f"/contract/{path.name}", blob)
    fileobj = io.BytesIO(blob)
    fileobj.name = path.name  # the suffix says the format, as a file's name would
    for source in (fileobj, url):
        r, got = _read(source)
        _same(frames, got)
        assert r.report.as_dict() == ref.report.as_dict()
        assert sorted(r.topics) == sorted(ref.topics)
        for topic, td in ref.topics.items():
            np.testing.assert_array_equal(td.t_ns, r.topics[topic].t_ns)
    assert not fileobj.closed  # a caller's file object is the caller's to close


@pytest.mark.parametrize("fmt", sorted(READERS))
def test_every_reader_sniffs_its_own_files_and_no_other(fmt, demo_logs):
    heads = {f: p.read_bytes()[:64] for f, p in demo_logs.items() if f in READERS}
    cls = READERS[fmt]
    if fmt not in heads:
        pytest.skip(f"no {fmt} log on this machine (../shared/realdata)")
    assert cls.sniff(heads[fmt])
    for other, head in heads.items():
        if other != fmt:
            assert not cls.sniff(head), f"{fmt} claims a {other} file"
    assert all(SUFFIXES[s] == fmt for s in cls.suffixes)
    assert detect_format(demo_logs[fmt]) == fmt


def test_a_file_object_without_a_name_is_recognised_by_its_bytes(demo_logs):
    blob = demo_logs["blf"].read_bytes()
    r, frames = _read(io.BytesIO(blob))
    assert r.format == "blf" and len(frames) > 0


def test_a_new_reader_takes_one_class_and_one_registry_line(tmp_path, monkeypatch, demo_frames):
    """A toy text format (``# vehest-toy``, then ``t_ns id_hex ext data_hex`` lines) registered like
    a real reader; ingest decodes it through the DBC like any CAN log, and its trip table
    equals the one from the same frames as BLF."""
    from vehest_cli.config import load_config
    from vehest_cli.io import formats
    from vehest_cli.io.ingest import ingest_log
    from vehest_cli.sim.writers import to_messages, write_blf

    from .conftest import DEFAULT_CONFIG

    class ToyReader(Reader):
        format, suffixes = "toy", (".toylog",)

        @staticmethod
        def sniff(head):
            return head.startswith(b"# vehest-toy")

        def __iter__(self):
            with self.src.open() as f:
                rows = [ln.split() for ln in f.read().decode().splitlines()[1:] if ln.strip()]
            n = len(rows)
            data = np.zeros((n, 64), np.uint8)
            for i, r in enumerate(rows):
                b = bytes.fromhex(r[3])
                data[i, : len(b)] = np.frombuffer(b, np.uint8)
            length = np.array([len(r[3]) // 2 for r in rows], np.uint8)
            self.report.data_frames = n
            yield FrameBatch(np.array([int(r[0]) for r in rows], np.int64),
                             np.array([int(r[1], 16) for r in rows], np.uint32),
                             np.array([r[2] == "1" for r in rows]), np.ones(n, np.uint16), length, length > 8, data)

    monkeypatch.setattr(formats, "READERS", dict(formats.READERS))
    monkeypatch.setattr(formats, "SUFFIXES", dict(formats.SUFFIXES))
    formats.register_reader(ToyReader)  # the one registry line
    with pytest.raises(ValueError):
        formats.register_reader(ToyReader)
    msgs = list(to_messages(demo_frames))
    toy = tmp_path / "drive.toylog"
    toy.write_text("# vehest-toy\n" + "".join(
        f"{round(m.timestamp * 1e9)} {m.arbitration_id:x} {int(m.is_extended_id)} {bytes(m.data).hex()}\n"
        for m in msgs if not (m.is_error_frame or m.is_remote_frame)))
    blf = tmp_path / "drive.blf"
    write_blf(demo_frames, blf)
    cfg = load_config(DEFAULT_CONFIG)
    a, b = ingest_log(toy, cfg), ingest_log(blf, cfg)
    assert a.meta["format"] == "toy" and sorted(a.channels) == sorted(b.channels)
    for ch in b.channels:
        np.testing.assert_allclose(a.columns[ch], b.columns[ch], rtol=1e-5, atol=1e-8, err_msg=ch)  # ns stamps truncated by the BLF writer, rounded here


@pytest.mark.skipif(not __import__("os").path.exists("/dev/zero"), reason="no /dev/zero")
def test_a_log_that_is_a_device_or_a_fifo_is_refused_before_reading(tmp_path):
    import os

    from vehest_cli.errors import LogFormatError

    link = tmp_path / "zero.asc"
    link.symlink_to("/dev/zero")
    with pytest.raises(LogFormatError, match="not a regular file"):
        open_reader(link)
    fifo = tmp_path / "pipe.blf"
    os.mkfifo(fifo)
    with pytest.raises(LogFormatError, match="not a regular file"):
        open_reader(fifo)


def test_a_url_whose_filesystem_is_not_installed_is_a_clean_config_error(tmp_path, capsys):
    from vehest_cli.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["info", "nosuchproto://bucket/trip.blf"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "nosuchproto" in err and "internal error" not in err


def test_raw_ingest_onto_an_existing_file_is_refused_and_the_file_kept(tmp_path, capsys):
    from vehest_cli.cli import main

    from .conftest import DEMO_DBC, REPO

    keep = tmp_path / "trip.parquet"
    keep.write_bytes(b"mine")
    with pytest.raises(SystemExit) as exc:
        main(["ingest", str(REPO / "sample_logs" / "demo_drive.blf"), "--dbc", str(DEMO_DBC), "--raw",
              "-o", str(keep)])
    assert exc.value.code == 2 and keep.read_bytes() == b"mine"
