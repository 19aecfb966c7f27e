"""BLF damage that lost data or crashed (issue 13), each reproduced before the fix: a file cut
inside a container keeps every complete object of the part present (python-can's BLFReader is
the reference), a container that inflates beyond its claimed size keeps all of it with a
warning, tiny or absurd header fields are refused cleanly."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from vehest_cli.io.blf import CONTAINER, FILE_HEADER, OBJ_BASE, BlfReader
from vehest_cli.io.frames import FrameBatch

from .conftest import REPO

DEMO = REPO / "sample_logs" / "demo_drive.blf"


def _ours(path, accelerated=None):
    r = BlfReader(path, accelerated=accelerated)
    return FrameBatch.concat(list(r)), r.report


def _keys(b: FrameBatch) -> set:
    return {(int(t), int(i), bytes(d[:n])) for t, i, d, n in zip(b.t_ns, b.can_id, b.data, b.length)}


def _python_can(path):
    import can

    out = []
    try:
        for m in can.BLFReader(str(path)):
            if not (m.is_error_frame or m.is_remote_frame):
                out.append((m.arbitration_id, bytes(m.data)))
    except Exception:  # python-can stops on damage; what it yielded before counts
        pass
    return out


def _containers(blob: bytes) -> list[tuple[int, int]]:
    """(offset, size) of each top-level object after the file header."""
    header_size = struct.unpack_from("<L", blob, 4)[0]
    pos, out = header_size, []
    while pos + OBJ_BASE.size <= len(blob):
        sig, _h, _v, size, _t = OBJ_BASE.unpack_from(blob, pos)
        if sig != b"LOBJ":
            break
        out.append((pos, size))
        pos += size + size % 4
    return out


def _cut_points(blob: bytes) -> list[int]:
    cons = _containers(blob)
    pts = []
    for off, size in cons[1:6]:  # inside the first few containers, at several depths
        pts += [off + OBJ_BASE.size + CONTAINER.size + k for k in (10, size // 4, size // 2, size - 40)]
    return pts


@pytest.mark.parametrize("accelerated", [True, False])
def test_a_cut_inside_a_container_keeps_every_complete_object(tmp_path, accelerated):
    from vehest_cli.io.blf import ACCELERATED

    if accelerated and not ACCELERATED:
        pytest.skip("the C scanner was not built")
    blob = DEMO.read_bytes()
    full, _ = _ours(DEMO, accelerated)
    for cut in _cut_points(blob):
        p = tmp_path / f"cut_{cut}.blf"
        p.write_bytes(blob[:cut])
        got, rep = _ours(p, accelerated)
        ref = _python_can(p)
        assert len(got) >= len(ref), f"cut at {cut}: python-can {len(ref)} frames, vehest {len(got)}"
        # the frames kept are the log's own (no invented or garbled frame)
        assert _keys(got) <= _keys(full)
        assert rep.truncated and any("reading stopped" in w for w in rep.warnings)


def _rewrite_first_container(blob: bytes, claimed: int) -> bytes:
    off, size = _containers(blob)[0]
    head = bytearray(blob[off: off + OBJ_BASE.size + CONTAINER.size])
    struct.pack_into("<L", head, OBJ_BASE.size + 8, claimed)  # uncompressed size field
    return blob[:off] + bytes(head) + blob[off + len(head):]


def test_a_container_that_claims_too_little_keeps_all_it_holds(tmp_path):
    blob = DEMO.read_bytes()
    p = tmp_path / "small_claim.blf"
    p.write_bytes(_rewrite_first_container(blob, 100))
    got, rep = _ours(p)
    full, _ = _ours(DEMO)
    assert len(got) == len(full)
    assert any("claims 100" in w for w in rep.warnings)


@pytest.mark.parametrize("size", [16, 20, 31])
def test_a_container_object_too_small_for_its_header_is_damage_not_a_crash(tmp_path, size):
    blob = bytearray(DEMO.read_bytes())
    off, _ = _containers(bytes(blob))[0]
    struct.pack_into("<L", blob, off + 8, size)
    p = tmp_path / "tiny.blf"
    p.write_bytes(bytes(blob[: off + 64]))
    got, rep = _ours(p)
    assert len(got) == 0 and rep.truncated and any("container" in w for w in rep.warnings)


@pytest.mark.parametrize("year", [9999, 1601, 2262, 1969])
def test_an_absurd_start_year_is_refused_as_absolute_time(tmp_path, year):
    blob = bytearray(DEMO.read_bytes())
    struct.pack_into("<H", blob, FILE_HEADER.size - 32, year)  # SYSTEMTIME start: year first
    p = tmp_path / "year.blf"
    p.write_bytes(bytes(blob))
    got, rep = _ours(p)
    full, _ = _ours(DEMO)
    assert len(got) == len(full)
    assert rep.start_ns is None and any("start time" in w for w in rep.warnings)
    np.testing.assert_array_equal(np.diff(got.t_ns), np.diff(full.t_ns))


@pytest.mark.parametrize("name", ["issue_1905.blf", "test_CanFdMessage64.blf", "test_CanMessage.blf",
                                  "test_CanFdMessage.blf", "old_logfile_e12db336.blf"])
def test_third_party_blf_cut_anywhere_keeps_at_least_what_python_can_reads(tmp_path, name):
    from .conftest import realdata

    path = realdata("python-can", name)
    blob = path.read_bytes()
    full, _ = _ours(path)
    rng = np.random.default_rng(13)
    cuts = sorted(set(rng.integers(FILE_HEADER.size, len(blob), 12).tolist()
                      + [off + k for off, size in _containers(blob) for k in (OBJ_BASE.size + 20, size // 2)]))
    for cut in cuts[:40]:
        p = tmp_path / "cut.blf"
        p.write_bytes(blob[:cut])
        got, rep = _ours(p)
        ref = _python_can(p)
        assert len(got) >= len(ref), f"{name} cut at {cut}: python-can {len(ref)}, vehest {len(got)}"
        assert _keys(got) <= _keys(full)


@pytest.mark.parametrize("accelerated", [True, False])
def test_a_cut_between_two_containers_is_reported(tmp_path, accelerated):
    """A file cut exactly after a container (a copy or download that stopped) holds nothing
    damaged, so before the header's recorded size was compared, 11 of the demo log's 38 such
    cuts read as complete logs.  Each is now truncated with a warning, keeps exactly the
    frames of the complete file up to that point, and the complete file is not flagged."""
    blob = DEMO.read_bytes()
    full, rep = _ours(DEMO, accelerated)
    assert not rep.truncated and not rep.warnings
    ends = [off + size + size % 4 for off, size in _containers(blob)][:-1]
    assert len(ends) > 20
    for end in ends if accelerated else ends[::5]:  # the pure-Python scan: every fifth (time)
        p = tmp_path / "cut.blf"
        p.write_bytes(blob[:end])
        got, rep = _ours(p, accelerated)
        assert rep.truncated, end
        assert any("header records" in w or "incomplete" in w for w in rep.warnings), rep.warnings
        assert 0 < len(got) < len(full)
        upto = full.take(np.flatnonzero(full.t_ns <= got.t_ns.max()))
        assert _keys(got) == _keys(upto)  # the file's frames up to the cut, no more, no fewer
