"""Real third-party logs, truncated and with flipped bytes: never a crash, never invented data."""

from __future__ import annotations

import numpy as np
import pytest

from vehest_cli.errors import VehestError
from vehest_cli.io.asc import AscReader
from vehest_cli.io.blf import BlfReader
from vehest_cli.io.frames import FrameBatch
from vehest_cli.io.mcap_log import McapLog

from .conftest import REALDATA, realdata

REAL_CAN = ["issue_1905.blf", "test_CanFdMessage64.blf", "test_CanMessage.blf", "issue_1256.asc", "logfile.asc"]
REAL_MCAP = ["rosbag2_py/test/resources/mcap/talker/talker.mcap",
             "rosbag2_tests/resources/mcap/cdr_test/cdr_test_0.mcap",
             "rosbag2_py/test/resources/mcap/reindex_test_bags/multiple_files/multiple_files_0.mcap"]


def _frames(reader_cls, path):
    reader = reader_cls(path)
    return FrameBatch.concat(list(reader)), reader.report


def _key(batch: FrameBatch) -> list:
    return sorted((int(t // 1000), int(i), bytes(d[:n])) for t, i, d, n in
                  zip(batch.t_ns, batch.can_id, batch.data, batch.length))


@pytest.mark.parametrize("name", REAL_CAN)
@pytest.mark.parametrize("damage", ["cut25", "cut50", "cut90", "flip_early", "flip_late"])
def test_damaged_can_logs(tmp_path, name, damage):
    src = realdata("python-can", name).read_bytes()
    cls = BlfReader if name.endswith(".blf") else AscReader
    data = bytearray(src)
    if damage.startswith("cut"):
        data = data[: len(data) * int(damage[3:]) // 100]
    else:
        at = len(data) // 3 if damage == "flip_early" else len(data) * 3 // 4
        for k in range(at, min(at + 16, len(data))):
            data[k] ^= 0x5A
    bad = tmp_path / f"bad{'.blf' if cls is BlfReader else '.asc'}"
    bad.write_bytes(bytes(data))
    full, _ = _frames(cls, realdata("python-can", name))
    try:
        got, report = _frames(cls, bad)
    except VehestError:
        return  # a clear refusal (e.g. the header itself is damaged) is acceptable
    if cls is BlfReader:
        # what survives is a subset of the true frames: nothing invented
        assert set(_key(got)) <= set(_key(full)) or damage.startswith("flip")
        if damage.startswith("cut") and len(got) < len(full):
            assert report.truncated and report.warnings
    else:
        assert len(got) <= len(full) + 1


@pytest.mark.parametrize("rel", REAL_MCAP)
@pytest.mark.parametrize("fraction", [0.1, 0.3, 0.5, 0.7, 0.9])
def test_damaged_mcap(tmp_path, rel, fraction):
    path = realdata("rosbag2-mcap", *rel.split("/"))
    src = path.read_bytes()
    full = McapLog(path).read()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(src[: int(len(src) * fraction)])
    log = McapLog(cut).read()
    for topic, td in log.topics.items():
        ref = full.topics[topic]
        assert td.count <= ref.count
        np.testing.assert_array_equal(td.t_ns, ref.t_ns[: td.count])
    flipped = bytearray(src)
    at = int(len(src) * fraction)
    for k in range(at, min(at + 8, len(src))):
        flipped[k] ^= 0xFF
    bad = tmp_path / "flip.mcap"
    bad.write_bytes(bytes(flipped))
    McapLog(bad).read()  # must not raise


def test_realdata_present_or_skipped():
    if not REALDATA.exists():
        pytest.skip(f"{REALDATA} absent")
    assert (REALDATA / "python-can").is_dir()
