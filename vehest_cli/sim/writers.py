"""Writers of simulated recordings: BLF, ASC and candump through python-can, MCAP through mcap.

Every writer is deterministic for the same frames (python-can's ASCWriter dates its header
with the wall clock: the date lines are rewritten to the trip's start time afterwards).
"""

from __future__ import annotations

import json
import re
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from .canbus import Frames

G0 = 9.80665
DemoFrames = Frames


START_UNIX_S = 1_767_225_600.0  # 2026-01-01T00:00:00Z: a fixed start makes files reproducible


def to_messages(frames: DemoFrames, start_s: float = START_UNIX_S, channel: int = 0):
    import can

    for t, fid, ext, fd, d in zip(frames.t_ns.tolist(), frames.can_id.tolist(), frames.extended.tolist(),
                                  frames.fd.tolist(), frames.data):
        yield can.Message(timestamp=start_s + t / 1e9, arbitration_id=fid, is_extended_id=ext, is_fd=fd,
                          bitrate_switch=fd, data=d, channel=channel, dlc=len(d))


def write_blf(frames: DemoFrames, path: Path, start_s: float = START_UNIX_S) -> None:
    import can

    with can.BLFWriter(str(path)) as w:
        for m in to_messages(frames, start_s):
            w.on_message_received(m)


def write_asc(frames: DemoFrames, path: Path, start_s: float = START_UNIX_S) -> None:
    import can

    with can.ASCWriter(str(path)) as w:
        for m in to_messages(frames, start_s):
            w.on_message_received(m)
        stamp = w._format_header_datetime(datetime.fromtimestamp(start_s, tz=timezone.utc).replace(tzinfo=None))
    text = Path(path).read_text()
    text = re.sub(r"^date .*$", f"date {stamp}", text, count=1, flags=re.M)
    text = re.sub(r"^(Begin Triggerblock) .*$", rf"\1 {stamp}", text, count=1, flags=re.M)
    Path(path).write_text(text)


def write_candump(frames: DemoFrames, path: Path, start_s: float = START_UNIX_S) -> None:
    """candump ``-L`` format (``can0``) through python-can's ``CanutilsLogWriter``."""
    import can

    with can.CanutilsLogWriter(str(path), channel="can0") as w:
        for m in to_messages(frames, start_s, channel="can0"):
            w.on_message_received(m)


def write_trc(frames: DemoFrames, path: Path, start_s: float = START_UNIX_S) -> None:
    """PCAN ``.trc`` (version 2.1) through python-can's ``TRCWriter``, which does not write CAN
    FD: the FD frames are left out (so this is not one of ``WRITERS``)."""
    import can

    with can.TRCWriter(str(path), channel=1) as w:
        for m in to_messages(frames, start_s, channel=1):
            if not m.is_fd:
                w.on_message_received(m)


def write_mf4_signals(frames: DemoFrames, path: Path, dbc: Path, start_s: float = START_UNIX_S,
                      source: str = "CAN1") -> None:
    """An MF4 of decoded signals, as a measurement tool (Vector CANape, ETAS INCA) records a
    bus: each DBC message one data group (its raster) with its own time master, each signal a
    channel ``SIGNAL\\SOURCE`` (CANape's device suffix) in the DBC's unit.  Frames are decoded
    by cantools and written by asammdf, no vehest code in between."""
    import cantools
    from asammdf import MDF, Signal

    db = cantools.database.load_file(str(dbc))
    by_id = {(m.frame_id, m.is_extended_frame): m for m in db.messages}
    rows: dict[str, tuple[list, list]] = {}
    for t, fid, ext, d in zip(frames.t_ns.tolist(), frames.can_id.tolist(), frames.extended.tolist(), frames.data):
        msg = by_id.get((fid, ext))
        if msg is None:
            continue
        times, values = rows.setdefault(msg.name, ([], []))
        times.append(t / 1e9)
        values.append(msg.decode(bytes(d), decode_choices=False, scaling=True))
    mdf = MDF(version="4.10")
    mdf.header.start_time = datetime.fromtimestamp(start_s, tz=timezone.utc)
    for name, (times, values) in rows.items():
        msg = db.get_message_by_name(name)
        t = np.asarray(times)
        sigs = [Signal(np.asarray([v.get(s.name, np.nan) for v in values], np.float64), t,
                       name=f"{s.name}\\{source}", unit=s.unit or "") for s in msg.signals]
        mdf.append(sigs, acq_name=name, comment=f"raster of {name}")
    mdf.save(str(path), overwrite=True)
    mdf.close()


def _imu_rows(frames: DemoFrames, imu_hz: float):
    """(time s, ax, ay, az, wx, wy, wz) rows of the IMU topic: the simulated IMU when the
    frames carry one (``truth["imu"]``), else a synthetic signal (demo bus)."""
    imu = frames.truth.get("imu")
    if imu is not None:
        t = imu["t"]
        step = max(1, int(round(1.0 / (imu_hz * (t[1] - t[0])))))
        cols = [imu[k][::step] for k in ("ax", "ay", "az", "wx", "wy", "wz")]
        return zip(t[::step].tolist(), *(c.tolist() for c in cols))
    rng = np.random.default_rng(frames.truth["seed"] + 7)
    rows = []
    for k in range(int(frames.truth["duration_s"] * imu_hz)):
        rows.append((k / imu_hz, float(np.cos(k / 500)), float(rng.normal(0, 0.1)), G0 + float(rng.normal(0, 0.3)),
                     float(rng.normal(0, 0.01)), float(rng.normal(0, 0.01)), float(np.sin(k / 300))))
    return rows


def write_mcap(frames: DemoFrames, path: Path, start_s: float = START_UNIX_S, imu_hz: float = 100.0) -> None:
    """CAN frames as JSON ``/can/frames`` plus an IMU topic ``/imu`` (JSON, ROS-like fields)."""
    from mcap.writer import Writer

    start_ns = int(start_s * 1e9)
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="", library="vehest demo_bus")
        can_schema = w.register_schema("vehest.CanFrame", "jsonschema", json.dumps({
            "type": "object", "properties": {"id": {"type": "integer"}, "extended": {"type": "boolean"},
                                             "data": {"type": "array"}, "bus": {"type": "integer"}}}).encode())
        imu_schema = w.register_schema("vehest.Imu", "jsonschema", json.dumps({"type": "object"}).encode())
        can_ch = w.register_channel("/can/frames", "json", can_schema)
        imu_ch = w.register_channel("/imu", "json", imu_schema)
        for t, fid, ext, d in zip(frames.t_ns.tolist(), frames.can_id.tolist(), frames.extended.tolist(), frames.data):
            w.add_message(can_ch, log_time=start_ns + t, publish_time=start_ns + t, data=json.dumps(
                {"id": fid, "extended": ext, "data": list(d), "bus": 1}).encode())
        for ts, ax, ay, az, wx, wy, wz in _imu_rows(frames, imu_hz):
            stamp = start_ns + int(round(ts * 1e9))
            msg = {"header": {"stamp": {"sec": stamp // 10**9, "nanosec": stamp % 10**9}, "frame_id": "imu"},
                   "angular_velocity": {"x": wx, "y": wy, "z": wz},
                   "linear_acceleration": {"x": ax, "y": ay, "z": az}}
            w.add_message(imu_ch, log_time=stamp + 2_000_000, publish_time=stamp, data=json.dumps(msg).encode())
        w.finish()


WRITERS = {".blf": write_blf, ".asc": write_asc, ".mcap": write_mcap, ".log": write_candump}




def write_mcap_ros2(frames: DemoFrames, path: Path, start_s: float = START_UNIX_S, imu_hz: float = 100.0) -> None:
    """ROS 2 (CDR) recording: ``/imu`` as ``sensor_msgs/msg/Imu``, classic CAN frames on ``/can/rx``
    as ``can_msgs/msg/Frame`` (CAN FD frames do not fit that message and are left out)."""
    from mcap_ros2.writer import Writer

    from .ros2_msgs import CAN_FRAME, IMU

    start_ns = int(start_s * 1e9)
    with open(path, "wb") as f:
        w = Writer(f)
        imu = w.register_msgdef("sensor_msgs/msg/Imu", IMU)
        can_schema = w.register_msgdef("can_msgs/msg/Frame", CAN_FRAME)
        dur = frames.truth["duration_s"]
        rng = np.random.default_rng(frames.truth["seed"] + 11)
        events = []
        for k in range(int(dur * imu_hz)):
            events.append((int(k * 1e9 / imu_hz), 0, k))
        for i, t in enumerate(frames.t_ns.tolist()):
            if not frames.fd[i]:
                events.append((t, 1, i))
        events.sort()
        zero9 = [0.0] * 9
        for t, kind, i in events:
            stamp = start_ns + t
            header = {"stamp": {"sec": stamp // 10**9, "nanosec": stamp % 10**9}, "frame_id": "base_link"}
            if kind == 0:
                msg = {"header": header, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
                       "orientation_covariance": zero9,
                       "angular_velocity": {"x": float(rng.normal(0, 0.01)), "y": float(rng.normal(0, 0.01)),
                                            "z": float(np.sin(i / 300))},
                       "angular_velocity_covariance": zero9,
                       "linear_acceleration": {"x": float(np.cos(i / 500)), "y": float(rng.normal(0, 0.1)),
                                               "z": G0 + float(rng.normal(0, 0.3))},
                       "linear_acceleration_covariance": zero9}
                w.write_message("/imu", imu, msg, log_time=stamp + 1_000_000, publish_time=stamp)
            else:
                d = frames.data[i]
                msg = {"header": header, "id": int(frames.can_id[i]), "is_rtr": False,
                       "is_extended": bool(frames.extended[i]), "is_error": False, "dlc": len(d),
                       "data": list(d.ljust(8, b"\0"))}
                w.write_message("/can/rx", can_schema, msg, log_time=stamp, publish_time=stamp)
        w.finish()
