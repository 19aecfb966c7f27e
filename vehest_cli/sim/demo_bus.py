"""Demo CAN bus recordings on ``configs/vehest_demo.dbc``: plausible signals, real file formats.

This is a kinematic sketch of a drive (speed profile with stops, grade, turns, vertical
vibration growing with speed), not the physical trip simulator: it exists so the readers,
decoder and aligner can be exercised and benchmarked on logs that look like a vehicle's
(11 messages, 500 Hz CAN FD accelerometers down to 10 Hz diagnostics, J1939-style 29-bit
ids, a multiplexed message, Motorola and Intel signals, timing jitter).  The frames are
encoded vectorised and written with python-can's ``BLFWriter``/``ASCWriter`` (so the files
are independent of vehest's own reader) or the ``mcap`` writer.

``python -m vehest_cli.sim.demo_bus OUT.blf --seconds 60 --seed 1``
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from .canbus import Frames, bus_frames
from .writers import START_UNIX_S, WRITERS, write_blf, write_mcap, write_mcap_ros2  # noqa: F401 (re-exported)

G0 = 9.80665
DEMO_DBC = Path(__file__).resolve().parents[2] / "configs" / "vehest_demo.dbc"


DemoFrames = Frames


def _lowpass_noise(rng, n, fs, fc, scale):
    from scipy import signal as sps

    sos = sps.butter(2, fc, fs=fs, output="sos")
    return sps.sosfilt(sos, rng.standard_normal(n)) * scale


def drive_profile(duration_s: float, fs: float, rng) -> dict[str, np.ndarray]:
    """Speed [m/s], acceleration, grade, curvature on a uniform time base."""
    n = int(duration_s * fs) + 1
    t = np.arange(n) / fs
    # speed targets every 20-60 s, with stops
    targets, times = [0.0], [0.0]
    while times[-1] < duration_s:
        times.append(times[-1] + rng.uniform(20, 60))
        targets.append(0.0 if rng.random() < 0.2 else rng.uniform(5, 30))
    target = np.interp(t, times, targets)
    v = np.zeros(n)
    for i in range(1, n):  # first-order driver with acceleration limits
        a = np.clip((target[i] - v[i - 1]) * 0.25, -3.0, 2.0)
        v[i] = max(0.0, v[i - 1] + a / fs)
    accel = np.gradient(v, 1 / fs)
    dist = np.cumsum(v) / fs
    grade = 0.04 * np.sin(2 * np.pi * dist / 1500.0) + 0.02 * np.sin(2 * np.pi * dist / 370.0)
    curvature = 0.01 * np.sin(2 * np.pi * dist / 800.0) ** 5
    return {"t": t, "speed": v, "accel": accel, "grade": grade, "curvature": curvature, "distance": dist}


def demo_frames(duration_s: float = 60.0, seed: int = 1, dbc: Path = DEMO_DBC) -> DemoFrames:
    """Every frame of a demo drive, time-ordered, encoded with the demo DBC."""
    import cantools

    rng = np.random.default_rng(seed)
    db = cantools.database.load_file(str(dbc))
    fs = 1000.0
    p = drive_profile(duration_s, fs, rng)
    t, v = p["t"], p["speed"]
    n = t.size
    rough = 0.3 + 0.7 * (np.sin(2 * np.pi * p["distance"] / 2000.0) > 0)
    vib = np.clip(v / 20.0, 0, 1.5) * rough
    body = G0 + _lowpass_noise(rng, n, fs, 2.0, 4.0) * vib
    wheels = {c: G0 + _lowpass_noise(rng, n, fs, 15.0, 12.0) * vib for c in ("FL", "FR", "RL", "RR")}
    gear = np.select([v < 0.5, v < 5, v < 9, v < 14, v < 19, v < 24], [0, 1, 2, 3, 4, 5], 6)
    ratios = np.array([0.0, 3.6, 2.1, 1.4, 1.0, 0.8, 0.65])
    wheel_r = 0.31
    eng_rpm = np.maximum(800.0, v / wheel_r * ratios[gear] * 3.9 * 60 / (2 * np.pi))
    mass = 1460.0
    force = mass * (p["accel"] + G0 * np.sin(p["grade"])) + 0.5 * 1.2 * 0.7 * v**2 + 0.012 * mass * G0
    wheel_torque = np.maximum(force, 0) * wheel_r
    eng_torque = np.where(gear > 0, wheel_torque / np.maximum(ratios[gear] * 3.9 * 0.92, 1e-6), 0.0)
    brake = (force < -300).astype(float)
    clutch = np.r_[False, np.diff(gear) != 0].astype(float)
    yaw = v * p["curvature"]
    steer = np.degrees(2.59 * p["curvature"]) * 15.0
    physical = {
        "SUSP_ACCEL": {"AccZ_Body": body, **{f"AccZ_{c}": w for c, w in wheels.items()}},
        "IMU_DATA": {"AccX": p["accel"] + G0 * np.sin(p["grade"]), "AccY": v * yaw,
                     "YawRate": np.degrees(yaw), "ImuTemp": 25.0 + 0 * t},
        "IMU_RATES": {"PitchRate": np.degrees(_lowpass_noise(rng, n, fs, 1.5, 0.02) * vib),
                      "RollRate": np.degrees(_lowpass_noise(rng, n, fs, 1.5, 0.03) * vib), "AccZ_Imu": body},
        "WHEEL_SPEEDS": {f"WhlSpd_{c}": v * 3.6 * (1 + 0.002 * k) for k, c in enumerate(("FL", "FR", "RL", "RR"))},
        "ENGINE_EEC1": {"EngTorqueMode": 1 + 0 * t, "DriverDemandPct": np.clip(eng_torque / 3, 0, 100),
                        "EngTorque": eng_torque, "EngSpeed": eng_rpm, "EngSourceAddr": 0 + 0 * t},
        "VEHICLE_CCVS": {"VehSpeed": v * 3.6, "BrakeSwitch": brake, "ClutchSwitch": clutch,
                         "ParkBrake": (v < 0.01).astype(float), "CruiseActive": 0 * t},
        "TRANSMISSION": {"Gear": gear.astype(float), "ShiftActive": clutch, "TransTemp": 70 + 0 * t},
        "STEERING": {"SteerAngle": steer, "SteerRate": np.degrees(np.gradient(np.radians(steer), 1 / fs))},
        "BRAKE": {"BrakePressure": np.clip(-force / 100, 0, 400) * brake, "BrakePedal": brake, "AbsActive": 0 * t},
        "WHEEL_TORQUE": {"WheelTorque": wheel_torque},
        "DIAG_MUX": {},
    }

    def diag(name, tm):
        if name != "DIAG_MUX":
            return None
        return {"DiagPage": np.arange(tm.size) % 3, "BatteryVoltage": 13.8 + 0.1 * np.sin(tm),
                "CoolantTemp": 88 + 0 * tm, "Odometer": 12345.6 + np.interp(tm, t, p["distance"]) / 1000,
                "AmbientTemp": 12.5 + 0 * tm, "FuelLevel": 60 - tm / 3600}

    del physical["DIAG_MUX"]
    truth = {"generator": "vehest_cli.sim.demo_bus", "seed": seed, "duration_s": duration_s, "mass_kg": mass,
             "note": "kinematic demo drive, not the physical trip simulator"}
    return bus_frames(db, fs, physical, duration_s, rng, extra=diag, truth=truth)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path, nargs="+", help="output files: .blf, .asc, .mcap")
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--ros2", action="store_true", help="MCAP as ROS 2 (CDR) instead of JSON")
    ap.add_argument("--truncate", type=float, help="keep only this fraction of the file (a damaged log)")
    a = ap.parse_args(argv)
    frames = demo_frames(a.seconds, a.seed)
    for out in a.out:
        writer = write_mcap_ros2 if (a.ros2 and out.suffix.lower() == ".mcap") else WRITERS[out.suffix.lower()]
        writer(frames, out)
        if a.truncate:
            data = out.read_bytes()
            out.write_bytes(data[: int(len(data) * a.truncate)])
        print(f"{out}: {len(frames.t_ns)} frames, {a.seconds:g} s")




if __name__ == "__main__":
    main()
