"""MCAP reading against the mcap library's own reader and decoders."""

from __future__ import annotations

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from vehest_cli.io.frames import FrameBatch
from vehest_cli.io.mcap_log import McapLog, _flat

from .conftest import REALDATA, realdata

ROSBAGS = sorted(p.relative_to(REALDATA) for p in (REALDATA / "rosbag2-mcap").rglob("*.mcap")) \
    if (REALDATA / "rosbag2-mcap").exists() else []


def _reference(path):
    """Per topic: decoded messages flattened, and log times, via the library's seeking reader."""
    out = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, channel, message in reader.iter_messages(log_time_order=False):
            out.setdefault(channel.topic, []).append(message)
    return out


@pytest.mark.parametrize("rel", [str(p) for p in ROSBAGS] or ["(realdata missing)"])
def test_rosbag2_files_match_the_mcap_library(rel):
    path = realdata(rel)
    ours = McapLog(path).read()
    ref = _reference(path)
    # every message of every channel is counted, in the library's own reading
    assert {t: len(m) for t, m in ref.items()} == {t: c for t, c in ours.channel_counts.items() if c}
    factory = DecoderFactory()
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    schemas = {ch.topic: summary.schemas.get(ch.schema_id) for ch in summary.channels.values()}
    encodings = {ch.topic: ch.message_encoding for ch in summary.channels.values()}
    for topic, messages in ref.items():
        if encodings[topic] != "cdr":
            assert topic not in ours.topics
            assert any(topic in w for w in ours.report.warnings)
            continue
        try:
            decoder = factory.decoder_for("cdr", schemas[topic])
            decoded = [_flat(decoder(m.data)) for m in messages]
        except Exception:  # the library cannot decode it (service-event schemas): we must say so
            assert topic not in ours.topics and any(topic in w for w in ours.report.warnings)
            continue
        td = ours.topics[topic]
        assert np.array_equal(td.t_ns, [m.log_time for m in messages])
        for field, col in td.fields.items():
            expect = np.array([d.get(field, np.nan) for d in decoded])
            np.testing.assert_array_equal(col, expect)
        assert set(td.fields) == set().union(*decoded) if decoded else True


def test_truncated_mcap_keeps_messages_before_the_damage(tmp_path, demo_frames):
    from vehest_cli.sim.demo_bus import write_mcap_ros2

    full_path = tmp_path / "full.mcap"
    write_mcap_ros2(demo_frames, full_path)
    full = McapLog(full_path).read().topics["/imu"]
    src = full_path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(src[: len(src) // 2])
    log = McapLog(cut).read()
    assert log.report.truncated and "reading stopped" in log.report.warnings[0]
    part = log.topics["/imu"]
    assert 0 < part.count < full.count
    np.testing.assert_array_equal(part.t_ns, full.t_ns[: part.count])
    np.testing.assert_array_equal(part.fields["linear_acceleration.z"], full.fields["linear_acceleration.z"][: part.count])


def test_cut_in_the_summary_section_loses_nothing(tmp_path):
    src = realdata("rosbag2-mcap", "rosbag2_py", "test", "resources", "mcap", "talker", "talker.mcap").read_bytes()
    whole = McapLog(realdata("rosbag2-mcap", "rosbag2_py", "test", "resources", "mcap", "talker", "talker.mcap")).read()
    head = tmp_path / "head.mcap"
    head.write_bytes(src[: int(len(src) * 0.2)])  # inside the first chunk
    assert McapLog(head).read().report.truncated
    tail_cut = tmp_path / "tail.mcap"
    tail_cut.write_bytes(src[: int(len(src) * 0.8)])  # data section intact, summary cut
    log = McapLog(tail_cut).read()
    assert {k: v.count for k, v in log.topics.items()} == {k: v.count for k, v in whole.topics.items()}


def test_flipped_bytes_in_mcap_do_not_crash(tmp_path):
    src = bytearray(realdata("rosbag2-mcap", "rosbag2_tests", "resources", "mcap", "cdr_test", "cdr_test_0.mcap")
                    .read_bytes())
    for k in range(200, 260):
        src[k] ^= 0xFF
    bad = tmp_path / "flipped.mcap"
    bad.write_bytes(bytes(src))
    log = McapLog(bad).read()  # must not raise: damage is a warning, what was intact is kept
    assert log.report.truncated or log.report.warnings


def test_json_topics_and_can_frames(demo_logs, demo_frames):
    log = McapLog(demo_logs["mcap"]).read()
    imu = log.topics["/imu"]
    assert imu.encoding == "json" and "linear_acceleration.z" in imu.fields
    with open(demo_logs["mcap"], "rb") as f:
        import json

        ref = [json.loads(m.data) for _s, ch, m in make_reader(f).iter_messages(topics=["/imu"], log_time_order=False)]
    np.testing.assert_array_equal(imu.fields["linear_acceleration.z"], [r["linear_acceleration"]["z"] for r in ref])
    frames = FrameBatch.concat(log.frames)
    assert len(frames) == len(demo_frames.data)
    assert np.array_equal(frames.can_id, demo_frames.can_id)
    for i in range(0, len(frames), 997):
        assert bytes(frames.data[i, : frames.length[i]]) == demo_frames.data[i]


def test_ros2_imu_columnar_decoding_matches_library(tmp_path, demo_frames):
    from vehest_cli.sim.demo_bus import write_mcap_ros2

    path = tmp_path / "ros2.mcap"
    write_mcap_ros2(demo_frames, path)
    log = McapLog(path).read()
    ref = _reference(path)
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    schema = next(summary.schemas[c.schema_id] for c in summary.channels.values() if c.topic == "/imu")
    dec = DecoderFactory().decoder_for("cdr", schema)
    decoded = [_flat(dec(m.data)) for m in ref["/imu"]]
    for field in ("linear_acceleration.z", "angular_velocity.x", "header.stamp.nanosec", "orientation_covariance[8]"):
        np.testing.assert_array_equal(log.topics["/imu"].fields[field], [d[field] for d in decoded])
    # CAN frames carried as can_msgs/msg/Frame
    frames = FrameBatch.concat(log.frames)
    classic = ~demo_frames.fd
    assert len(frames) == int(classic.sum())


def test_header_time_base(tmp_path, demo_frames):
    from vehest_cli.sim.demo_bus import write_mcap_ros2

    path = tmp_path / "ros2.mcap"
    write_mcap_ros2(demo_frames, path)
    by_log = McapLog(path).read().topics["/imu"]
    by_header = McapLog(path, time_base="header").read().topics["/imu"]
    # the writer logged each IMU message 1 ms after its header stamp
    assert np.array_equal(by_log.t_ns - by_header.t_ns, np.full(by_log.t_ns.size, 1_000_000))


@pytest.mark.parametrize("chunking,index,compression", [
    (True, "all", "zstd"), (True, "none", "lz4"), (False, "none", "none"), (True, "all", "none")])
def test_chunk_reading_paths_match_the_library(tmp_path, chunking, index, compression):
    """Indexed chunks, unindexed chunks (walked), unchunked messages; mixed lengths and channels."""
    import json

    from mcap.writer import CompressionType, IndexType, Writer

    path = tmp_path / "mixed.mcap"
    rng = np.random.default_rng(1)
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=4096, use_chunking=chunking,
                   index_types=IndexType.ALL if index == "all" else IndexType.NONE,
                   compression={"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                                "none": CompressionType.NONE}[compression])
        w.start()
        s = w.register_schema("x", "jsonschema", b"{}")
        a, b = w.register_channel("/a", "json", s), w.register_channel("/b", "json", s)
        for k in range(3000):
            ch = a if k % 3 else b
            payload = {"v": float(rng.normal()), "k": k, "pad": "x" * int(rng.integers(0, 3))} if ch == b else \
                {"v": float(k), "k": k}
            w.add_message(ch, log_time=1000 * k, publish_time=1000 * k, data=json.dumps(payload).encode())
        w.finish()
    log = McapLog(path).read()
    assert not log.report.truncated
    ref = {}
    with open(path, "rb") as f:
        for _s, ch, m in make_reader(f).iter_messages(log_time_order=False):
            ref.setdefault(ch.topic, []).append((m.log_time, json.loads(m.data)))
    for topic, msgs in ref.items():
        td = log.topics[topic]
        np.testing.assert_array_equal(td.t_ns, [t for t, _ in msgs])
        np.testing.assert_array_equal(td.fields["v"], [d["v"] for _, d in msgs])
