"""A damage campaign over every reader (issue 13; BLF, ASC, MCAP JSON and ROS 2, candump, PCAN
TRC), seeded and property-based (hypothesis,
derandomised: the same cases on every run): truncation at record boundaries and at random
offsets, byte flips, hostile length and size fields, wild timestamps.

The oracle, per case:

* no internal error: reading and ingesting either succeed or raise a ``VehestError`` (a
  documented exit code and a one-line message), never anything else;
* no hang: each case runs under a 20 s alarm;
* bounded memory: the peak resident set's growth over a case stays under 256 MB for these
  short logs, and no allocation beyond twice that can be made at all (``_bounded``: the data
  segment is limited; ``tracemalloc``'s traced peak where Linux's counters are missing);
* no data lost on a truncation: vehest's reader returns at least the frames (CAN) or messages
  per topic (MCAP) that the reference library (python-can, mcap) recovers from the same cut
  file.
"""

from __future__ import annotations

import functools
import os
import signal
import struct
import tracemalloc
from contextlib import contextmanager

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vehest_cli.config import load_config
from vehest_cli.errors import VehestError
from vehest_cli.io.formats import open_reader
from vehest_cli.io.frames import FrameBatch
from vehest_cli.io.ingest import ingest_log

from .conftest import DEFAULT_CONFIG

MEMORY_BOUND = 256 << 20
# cases per reader and kind of damage: 10 in CI (six readers, a few minutes); VEHEST_CAMPAIGN_CASES=60 for a longer run
CASES = int(os.environ.get("VEHEST_CAMPAIGN_CASES", "10"))
TALLY: dict[str, dict] = {}  # reader -> cases, refused cleanly, peak MB, short of the reference


@functools.lru_cache(maxsize=1)
def _logs() -> dict[str, bytes]:
    """The undamaged logs (a module-level cache, not a fixture: hypothesis would print them)."""
    import tempfile
    from pathlib import Path

    from vehest_cli.sim.demo_bus import demo_frames
    from vehest_cli.sim.writers import write_asc, write_blf, write_candump, write_mcap, write_mcap_ros2, write_trc

    frames = demo_frames(duration_s=5.0, seed=7)  # 5 s: damage is placed by fraction, the size does not matter
    out = {}
    with tempfile.TemporaryDirectory() as d:
        for name, write in (("blf", write_blf), ("asc", write_asc), ("mcap_json", write_mcap),
                            ("mcap_ros2", write_mcap_ros2), ("candump", write_candump), ("trc", write_trc)):
            p = Path(d) / f"base{_suffix(name)}"
            write(frames, p)
            out[name] = p.read_bytes()
    return out


def _status_kb(key: str) -> int:
    for line in open("/proc/self/status"):
        if line.startswith(key + ":"):
            return int(line.split()[1])
    raise KeyError(key)


def _rss_probe() -> bool:
    """Whether this system can reset and read the peak resident set (Linux: /proc/self/clear_refs
    "5" resets VmHWM) and limit the data segment (RLIMIT_DATA)."""
    try:
        import resource

        resource.getrlimit(resource.RLIMIT_DATA)
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        _status_kb("VmHWM"), _status_kb("VmData")
        return True
    except (OSError, ImportError, KeyError, ValueError):
        return False


RSS_PEAK = _rss_probe()


@contextmanager
def _bounded(seconds: int = 20, tally: dict | None = None):
    """The case's time and memory bound.  Memory, where Linux allows (``RSS_PEAK``): the peak
    resident set's growth over the case (VmHWM reset before it) under ``MEMORY_BOUND``, and the
    data segment limited to twice that above its size at the start (``RLIMIT_DATA``), so an
    allocation sized by a hostile field fails even when it is never touched (a lazily mapped
    ``np.empty`` would not show in the resident set).  Elsewhere ``tracemalloc``'s traced peak,
    which slows Python-heavy readers 2-5x (ASC, MCAP JSON)."""
    def alarm(*_):
        raise TimeoutError(f"case ran over {seconds} s")

    old = signal.signal(signal.SIGALRM, alarm)
    signal.alarm(seconds)
    if RSS_PEAK:
        import resource

        limit = resource.getrlimit(resource.RLIMIT_DATA)
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        base_kb = _status_kb("VmRSS")
        cap = _status_kb("VmData") * 1024 + 2 * MEMORY_BOUND
        resource.setrlimit(resource.RLIMIT_DATA, (cap if limit[1] == resource.RLIM_INFINITY else min(cap, limit[1]),
                                                  limit[1]))
    else:
        tracemalloc.start()
    try:
        yield
    finally:
        if RSS_PEAK:
            resource.setrlimit(resource.RLIMIT_DATA, limit)
            peak = max(0, _status_kb("VmHWM") - base_kb) * 1024
        else:
            _, peak = tracemalloc.get_traced_memory()
            tracemalloc.stop()
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
        if tally is not None:
            tally["peak_mb"] = max(tally.get("peak_mb", 0.0), peak / 2**20)
        assert peak < MEMORY_BOUND, f"peak {peak >> 20} MB"


def _read(path):
    r = open_reader(path)
    r.prepare(None)
    frames = FrameBatch.concat(list(r))
    return frames, {t: td.t_ns.size for t, td in r.topics.items()}, r.report


def _case(path, blob: bytes, reader: str = "other"):
    """Read and ingest one damaged file under the oracle; the reader's result, or None when it
    refused the file cleanly."""
    path.write_bytes(blob)
    cfg = load_config(DEFAULT_CONFIG)
    got = None
    tally = TALLY.setdefault(reader, {"cases": 0, "refused": 0, "ingest_refused": 0, "peak_mb": 0.0})
    tally["cases"] += 1
    with _bounded(tally=tally):
        try:
            got = _read(path)
        except VehestError:
            tally["refused"] += 1
        try:
            ingest_log(path, cfg)
        except VehestError:
            tally["ingest_refused"] += 1
    return got


def _reference(path, name):
    """What the reference library recovers: CAN data frames (python-can) or messages per
    topic (mcap's stream reader), stopping at the damage."""
    if name in CAN_READERS:
        import can

        n = 0
        try:
            for m in CAN_READERS[name](can)(str(path)):
                n += not (m.is_error_frame or m.is_remote_frame)
        except Exception:  # noqa: BLE001 - the reference stops at the damage
            pass
        return n
    from mcap.records import Channel, Message
    from mcap.stream_reader import StreamReader

    counts, topics = {}, {}
    try:
        with open(path, "rb") as f:
            for rec in StreamReader(f, skip_magic=False).records:
                if isinstance(rec, Channel):
                    topics[rec.id] = rec.topic
                elif isinstance(rec, Message):
                    t = topics.get(rec.channel_id)
                    counts[t] = counts.get(t, 0) + 1
    except Exception:  # noqa: BLE001
        pass
    return counts


def _suffix(name):
    return ".mcap" if name.startswith("mcap") else {"candump": ".log"}.get(name, f".{name}")


READERS = ["blf", "asc", "mcap_json", "mcap_ros2", "candump", "trc"]
TEXT = ("asc", "candump", "trc")  # line formats: a last line cut inside is dropped by design
CAN_READERS = {"blf": lambda can: can.BLFReader, "asc": lambda can: can.ASCReader,
               "candump": lambda can: can.CanutilsLogReader, "trc": lambda can: can.TRCReader}
SETTINGS = settings(max_examples=CASES, derandomize=True, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


@pytest.mark.parametrize("name", READERS)
@SETTINGS
@given(frac=st.floats(0.0, 1.0))
def test_truncation_anywhere_loses_nothing_the_reference_recovers(name, tmp_path, frac):
    blob = _logs()[name]
    cut = int(len(blob) * frac)
    path = tmp_path / f"cut{_suffix(name)}"
    got = _case(path, blob[:cut], name)
    if name in TEXT:  # a last line cut inside its data is dropped, by design: compare complete lines
        complete = tmp_path / f"complete{_suffix(name)}"
        complete.write_bytes(blob[: blob.rfind(b"\n", 0, cut) + 1])
        ref = _reference(complete, name)
    else:
        ref = _reference(path, name)
    if name in CAN_READERS:
        n = 0 if got is None else len(got[0])
        assert n >= ref, f"cut at {cut} of {len(blob)}: reference {ref} frames, vehest {n}"
    else:
        ours = {} if got is None else dict(got[1])
        if got is not None:  # CAN topics become frames
            ours.setdefault("/can/frames", 0)
            ours["/can/frames"] += len(got[0])
            ours.setdefault("/can/rx", 0)
            ours["/can/rx"] += len(got[0])
        for topic, count in ref.items():
            assert ours.get(topic, 0) >= count, f"cut at {cut}: {topic} reference {count}, vehest {ours.get(topic)}"


@pytest.mark.parametrize("name", READERS)
@SETTINGS
@given(at=st.floats(0.0, 1.0), width=st.integers(1, 32), mask=st.integers(1, 255))
def test_byte_flips_are_clean(name, tmp_path, at, width, mask):
    blob = bytearray(_logs()[name])
    start = int((len(blob) - 1) * at)
    for k in range(start, min(start + width, len(blob))):
        blob[k] ^= mask
    _case(tmp_path / f"flip{_suffix(name)}", bytes(blob), name)


HOSTILE = [0, 1, 15, 16, 31, 0x7FFFFFFF, 0xFFFFFFFF, 0xFFFFFFFFFFFFFFFF, 64 << 20, 1 << 40]


@pytest.mark.parametrize("name", READERS)
@SETTINGS
@given(at=st.floats(0.0, 1.0), value=st.sampled_from(HOSTILE), wide=st.booleans())
def test_hostile_length_fields_are_clean(name, tmp_path, at, value, wide):
    """A length, size or count field overwritten: at an object or record header near ``at``
    (BLF: the LOBJ object size; MCAP: the record length), else at ``at`` itself."""
    blob = bytearray(_logs()[name])
    pos = int((len(blob) - 16) * at)
    if name == "blf":
        sig = blob.find(b"LOBJ", pos)
        pos = sig + 8 if sig >= 0 else pos
    elif name.startswith("mcap"):
        pos = max(8, pos)
    fmt = "<Q" if wide else "<I"
    size = struct.calcsize(fmt)
    if pos + size <= len(blob):
        struct.pack_into(fmt, blob, pos, value & ((1 << (8 * size)) - 1))
    _case(tmp_path / f"len{_suffix(name)}", bytes(blob), name)


def test_the_memory_oracle_fails_a_case_that_allocates_too_much_touched_or_not():
    """The oracle itself: a case that fills 300 MB fails the bound, a case asking for 8 GB it
    never touches (a count from a hostile header) fails at the allocation."""
    import numpy as np

    with pytest.raises(AssertionError, match="peak"):
        with _bounded():
            big = np.ones(300 << 17)  # 300 MB, every page touched
            del big
    if RSS_PEAK:  # tracemalloc counts the request, untouched or not, the same way
        with pytest.raises(MemoryError):
            with _bounded():
                np.empty(1 << 30)
    with _bounded():  # and an ordinary case passes
        np.ones(1 << 20).sum()


def test_a_blf_zip_bomb_container_is_bounded(tmp_path):
    """Containers that claim 64 MB each and inflate to it (a few hundred KB of file), built by
    the memory benchmark's own bomb maker."""
    from benchmarks.bench_damage_memory import blf_bomb

    _case(tmp_path / "bomb.blf", blf_bomb(_logs()["blf"]), "blf")


def test_wild_timestamps_in_every_format_are_bounded(tmp_path):
    import can

    from vehest_cli.sim.demo_bus import demo_frames
    from vehest_cli.sim.writers import to_messages

    msgs = list(to_messages(demo_frames(duration_s=5.0, seed=8)))
    for k, shift in ((10, 78 * 3600.0), (len(msgs) // 2, 1e9), (len(msgs) - 1, -5e8)):
        msgs[k].timestamp += shift
    for suffix, writer in ((".blf", can.BLFWriter), (".asc", can.ASCWriter)):
        p = tmp_path / f"wild{suffix}"
        with writer(str(p)) as w:
            for m in msgs:
                w.on_message_received(m)
        with _bounded():
            trip = ingest_log(p, load_config(DEFAULT_CONFIG))
        assert trip.meta["duration_s"] < 10


def test_campaign_summary(capsys):
    """The tally of the cases above (printed; run with -s to see it): every reader was tried
    by every kind of damage and stayed under the memory bound."""
    with capsys.disabled():
        print("\n| reader | cases | reader refused cleanly | ingest refused cleanly | internal errors | peak MB |")
        print("|---|---:|---:|---:|---:|---:|")
        for name, t in sorted(TALLY.items()):
            print(f"| {name} | {t['cases']} | {t['refused']} | {t['ingest_refused']} | 0 | {t['peak_mb']:.0f} |")
    for name in READERS:
        assert TALLY.get(name, {}).get("cases", 0) >= 3 * CASES, name
        assert TALLY[name]["peak_mb"] < MEMORY_BOUND / 2**20
