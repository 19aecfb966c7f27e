"""ASC reading: python-can's parser, vehest's batching, counts and damaged text."""

from __future__ import annotations

import can
import numpy as np
import pytest

from vehest_cli.io.asc import AscReader
from vehest_cli.io.frames import FrameBatch

from .conftest import realdata

ASC_FILES = ["issue_1256.asc", "issue_1299.asc", "logfile.asc", "logfile_errorframes.asc",
             "old_logfile_can_fd_b4890a33.asc", "single_frame.asc", "single_frame_us_locale.asc",
             "test_CanErrorFrames.asc", "test_CanFdMessage.asc", "test_CanFdMessage64.asc",
             "test_CanFdRemoteMessage.asc", "test_CanMessage.asc", "test_CanRemoteMessage.asc",
             "test_CanMessage.asc.gz"]


@pytest.mark.parametrize("name", ASC_FILES)
def test_third_party_asc_matches_python_can(name):
    path = realdata("python-can", name)
    reader = AscReader(path)
    batch = FrameBatch.concat(list(reader))
    msgs = list(can.LogReader(str(path)))  # relative seconds
    data = [m for m in msgs if not m.is_error_frame and not m.is_remote_frame]
    assert len(batch) == len(data)
    assert reader.report.error_frames == sum(m.is_error_frame for m in msgs)
    assert reader.report.remote_frames == sum(m.is_remote_frame and not m.is_error_frame for m in msgs)
    for i, m in enumerate(data):
        assert batch.can_id[i] == m.arbitration_id and bool(batch.extended[i]) == m.is_extended_id
        assert bytes(batch.data[i, : batch.length[i]]) == bytes(m.data)
        assert abs((batch.t_ns[i] - reader.report.start_ns) / 1e9 - m.timestamp) < 1e-9
        if isinstance(m.channel, int):
            assert batch.bus[i] == m.channel + 1


def test_demo_asc_equals_demo_blf(demo_logs):
    """The same drive written by python-can as ASC and BLF reads to the same frames."""
    from vehest_cli.io.blf import BlfReader

    a = FrameBatch.concat(list(AscReader(demo_logs["asc"])))
    b = FrameBatch.concat(list(BlfReader(demo_logs["blf"])))
    assert len(a) == len(b)
    # python-can's ASCWriter dates the header with the wall clock at writing and puts the
    # first frame at 0: compare times relative to the first frame (ASC keeps microseconds)
    ta, tb = a.t_ns - a.t_ns.min(), b.t_ns - b.t_ns.min()
    for fid in np.unique(b.can_id):
        ia, ib = np.flatnonzero(a.can_id == fid), np.flatnonzero(b.can_id == fid)
        assert np.array_equal(a.data[ia, :8], b.data[ib, :8])
        assert np.abs(ta[ia] - tb[ib]).max() <= 1000


def test_truncated_asc_keeps_complete_lines(tmp_path, demo_logs):
    text = demo_logs["asc"].read_bytes()
    cut = tmp_path / "cut.asc"
    cut.write_bytes(text[: len(text) // 2])
    batch = FrameBatch.concat(list(AscReader(cut)))
    full = FrameBatch.concat(list(AscReader(demo_logs["asc"])))
    assert 0 < len(batch) < len(full)
    n = len(batch) - 1  # the last, cut line may hold a partial payload
    assert np.array_equal(batch.can_id[:n], full.can_id[:n])
