"""``vehest init-config LOG [--dbc F ...] > vehest.yaml``: a commented starting config from
what a log holds, so a new user goes from an unknown log to a first estimate in two commands.

What it maps:

* MCAP topics of the standard ROS 2 types: ``sensor_msgs/msg/Imu`` (accelerations and rates),
  ``geometry_msgs/msg/TwistStamped`` and ``nav_msgs/msg/Odometry`` (speed, yaw rate);
  ``can_msgs/msg/Frame`` topics are CAN frames for the DBC;
* DBC signals of the messages the log actually carries, by name (J1939 names such as
  ``CCVS1.WheelBasedVehicleSpeed`` and ``EEC1.EngineSpeed``, and the common spellings of
  speed, engine speed, gear, brake, steering angle, wheel speeds, torque), each with its
  message's rate in the log;
* MF4 files of decoded signals (CANape, INCA): the same name patterns on ``group.channel``
  (the group's acquisition name, the channel name before its ``\\`` source suffix).

Everything it could not map is listed in comments, with the canonical channels still to
fill in; the file is valid as written (``tests/test_init_config.py`` loads and runs it).
"""

from __future__ import annotations

import re
from pathlib import Path

ROS2 = {
    "sensor_msgs/msg/Imu": {"accel_x": "linear_acceleration.x", "accel_y": "linear_acceleration.y",
                            "accel_z_body": "linear_acceleration.z", "roll_rate": "angular_velocity.x",
                            "pitch_rate": "angular_velocity.y", "yaw_rate": "angular_velocity.z"},
    "geometry_msgs/msg/TwistStamped": {"speed": "twist.linear.x", "yaw_rate": "twist.angular.z"},
    "nav_msgs/msg/Odometry": {"speed": "twist.twist.linear.x", "yaw_rate": "twist.twist.angular.z"},
}

# canonical channel -> signal-name patterns (searched in MESSAGE.SIGNAL, case-insensitive), best first
SIGNALS = {
    "speed": [r"^CCVS1?\.WheelBasedVehicleSpeed$", r"\bVeh(icle)?_?Sp(ee)?d\b", r"VehSpeed", r"VehicleSpeed$"],
    "engine_speed": [r"^EEC1\.EngineSpeed$", r"Eng(ine)?_?(Speed|Spd|RPM)$"],
    "engine_torque": [r"^EEC1\.ActualEnginePercentTorque$", r"Eng(ine)?_?Torque$"],
    "wheel_torque": [r"Wheel_?Torque$"],
    "gear": [r"^ETC2\.TransCurrentGear$", r"\.(Current)?Gear$"],
    "brake": [r"^EBC1\.BrakePedalPosition$", r"\.Brake_?(Pedal)?(_?Pos(ition)?)?$"],
    "clutch": [r"\.Clutch(_?Switch|_?Pedal)?$"],
    "accel_z_body": [r"Acc(el)?_?Z_?Body$"],
    "accel_z_fl": [r"Acc(el)?_?Z_?FL$"], "accel_z_fr": [r"Acc(el)?_?Z_?FR$"],
    "accel_z_rl": [r"Acc(el)?_?Z_?RL$"], "accel_z_rr": [r"Acc(el)?_?Z_?RR$"],
    "pitch_rate": [r"Pitch_?Rate$"], "roll_rate": [r"Roll_?Rate$"],
    "steering_angle": [r"Steer(ing)?_?(Wheel)?_?Angle$"],
    "wheel_speed_fl": [r"(Whl|Wheel)_?Sp(ee)?d_?FL$"], "wheel_speed_fr": [r"(Whl|Wheel)_?Sp(ee)?d_?FR$"],
    "wheel_speed_rl": [r"(Whl|Wheel)_?Sp(ee)?d_?RL$"], "wheel_speed_rr": [r"(Whl|Wheel)_?Sp(ee)?d_?RR$"],
    "accel_x": [r"(Acc|Accel)_?X$", r"LongAccel"], "accel_y": [r"(Acc|Accel)_?Y$", r"LatAccel"],
    "yaw_rate": [r"Yaw_?Rate$"],
}


def _q(text: str) -> str:
    """A YAML scalar that stays a string whatever the name holds."""
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def suggest(info: dict, dbc_signals: dict[str, list[str]]) -> tuple[dict[str, tuple[dict, str]], list[str]]:
    """``({channel: (mapping, why)}, notes)`` from ``vehest info``'s output and the DBC's
    signals of the messages the log carries (``message -> [signal, ...]``)."""
    chosen: dict[str, tuple[dict, str]] = {}
    notes = []
    mdf = [t for t in info.get("topics", []) if t.get("schema") == "mdf"]
    for ch, patterns in SIGNALS.items():  # MF4 decoded signals: the same name patterns, group.channel
        for pat in patterns:
            hit = next(((t, f) for t in mdf for f in t.get("field_names") or []
                        if re.search(pat, f"{t.get('encoding') or 'group'}.{f.split(chr(92))[0]}", re.IGNORECASE)),
                       None)
            if hit:
                t, f = hit
                chosen[ch] = ({"mdf_channel": f, "mdf_group": int(t["topic"].split("/")[1])},
                              f"MF4 group {t['topic'].split('/')[1]} at {t['rate_hz']:g} Hz")
                break
    for t in info.get("topics", []):
        if t.get("schema") == "mdf":
            names = t.get("field_names") or []
            notes.append(f"MF4 group {t['topic'].split('/')[1]} ({t.get('encoding') or 'no name'}, {t['rate_hz']:g} "
                         "Hz): " + ", ".join(names[:12]) + (" ..." if len(names) > 12 else ""))
            continue
        m = ROS2.get(t.get("schema") or "")
        if t.get("schema") == "can_msgs/msg/Frame":
            notes.append(f"topic {t['topic']} carries CAN frames: its signals come from the DBC")
            continue
        if m is None:
            if t.get("field_names"):
                notes.append(f"topic {t['topic']} ({t.get('schema') or 'no schema'}, {t['rate_hz']:g} Hz): fields "
                             + ", ".join(t["field_names"][:12]) + (" ..." if len(t["field_names"]) > 12 else ""))
            continue
        for ch, field in m.items():
            if ch not in chosen and field in set(t.get("field_names") or []):
                chosen[ch] = ({"topic": t["topic"], "field": field}, f"{t['schema']} at {t['rate_hz']:g} Hz")
    rates = {r["message"]: r["rate_hz"] for r in info.get("ids", []) if r.get("message")}
    names = [f"{msg}.{sig}" for msg, sigs in dbc_signals.items() for sig in sigs]
    for ch, patterns in SIGNALS.items():
        if ch in chosen:
            continue
        for pat in patterns:
            hit = next((n for n in names if re.search(pat, n, re.IGNORECASE)), None)
            if hit:
                msg = hit.split(".", 1)[0]
                chosen[ch] = ({"signal": hit}, f"{msg} at {rates.get(msg, 0):g} Hz in the log")
                break
    return chosen, notes


def render(log: str, info: dict, dbc: list[Path], chosen: dict, notes: list[str]) -> str:
    from ..channels import CANONICAL

    lines = [f"# vehest config started by `vehest init-config {Path(log).name}`: check every mapping, then",
             f"#   vehest estimate {Path(log).name} -c vehest.yaml",
             f"# the log: {info.get('format')}, {info.get('duration_s', 0):.0f} s, {info.get('data_frames', 0)} CAN "
             f"frames, {len(info.get('topics', []))} topics", ""]
    if dbc:
        lines += ["sources:", "  dbc:"] + [f"    - {_q(str(Path(p).resolve()))}" for p in dbc] + [""]
    lines.append("channels:            # required: false = a log without it just lacks the channel")
    if not chosen:
        lines.append("  {}                 # nothing recognised: map channels by hand (see the comments below)")
    for ch, (m, why) in chosen.items():
        body = ", ".join(f"{k}: {v if isinstance(v, int) else _q(v)}" for k, v in m.items())
        lines.append(f"  {ch}: {{{body}, required: false}}    # {why} (to {CANONICAL[ch].unit})")
    missing = [c for c in CANONICAL if c not in chosen]
    lines += ["", "# not mapped (add `NAME: {signal: MESSAGE.SIGNAL}`, `{topic: /t, field: a.b}` or `{mdf_channel: C}`):",
              "#   " + ", ".join(missing)]
    for n in notes:
        lines.append(f"# {n}")
    lines += ["", "vehicle:", "  preset: altima      # or your vehicle's values (README: vehicle)", ""]
    return "\n".join(lines) + "\n"


def init_config(log, cfg, dbc: list[Path], progress=None) -> str:
    from ..io.dbc import load_databases
    from ..io.info import log_info

    info = log_info(log, cfg, dbc, progress)
    present = {r["message"] for r in info.get("ids", []) if r.get("message")}
    signals: dict[str, list[str]] = {}
    for db in load_databases(list(cfg.sources.dbc) + list(dbc)) if (dbc or cfg.sources.dbc) else []:
        for m in db.messages:
            if m.name in present:
                signals[m.name] = [s.name for s in m.signals]
    chosen, notes = suggest(info, signals)
    return render(str(log), info, list(cfg.sources.dbc) + list(dbc), chosen, notes)
