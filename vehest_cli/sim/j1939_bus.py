"""A simulated truck's J1939 bus: the parameter groups of ``configs/j1939-truck.dbc`` at their
standard rates, from the ECUs that send them, with the real quirks.

=========  ======  ========  ==================================================================
group      SA      period    what
=========  ======  ========  ==================================================================
EEC1       0x00    20 ms     percent torques in whole percent, engine speed
EEC3       0x00    250 ms    the friction *map* (not the true, cold-oil friction)
EC1        0x00    1 s       reference torque: 40 bytes, a BAM transport-protocol session
CCVS1      0x00    100 ms    wheel-based speed with the nominal tyre radius, brake and clutch switches
ERC1/RC    0x0F    100 ms/5 s  engine brake percent torque / its reference (BAM)
ERC1/RC    0x10    100 ms/5 s  driveline retarder
ETC1       0x03    10 ms     output shaft speed, shift in process
ETC2       0x03    100 ms    current gear, actual ratio
EBC1       0x0B    100 ms    brake pedal position
VDC2       0x0B    10 ms     longitudinal acceleration (an IMU: ``a + g sin(grade)``, noise, bias)
VDS        0x1C    1 s       GNSS altitude (noise 1.5 m, a wandering bias) and course speed
CVW        0x2F    1 s       the weight the air suspension reports (bias up to 3 %), if it does
=========  ======  ========  ==================================================================
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .canbus import Frames
from .truck import Truck, TruckRun, TruckTrip

TRUCK_DBC = Path(__file__).resolve().parents[2] / "configs" / "j1939-truck.dbc"
SOURCES = {"engine": 0x00, "transmission": 0x03, "brakes": 0x0B, "engine_brake": 0x0F, "retarder": 0x10,
           "navigation": 0x1C, "suspension": 0x2F}


def _id(pgn: int, sa: int, priority: int = 6) -> int:
    return (priority << 26) | (pgn << 8) | sa


def _bam(payload: bytes, pgn: int, sa: int, t0: float) -> list[tuple[float, int, bytes]]:
    """A BAM session (SAE J1939-21): TP.CM (control 32) then TP.DT packets 50 ms apart."""
    n = -(-len(payload) // 7)
    cm = bytes([32, len(payload) & 0xFF, len(payload) >> 8, n, 0xFF, pgn & 0xFF, (pgn >> 8) & 0xFF, pgn >> 16])
    out = [(t0, _id(0xECFF, sa, 7), cm)]
    for k in range(n):
        chunk = payload[7 * k:7 * k + 7].ljust(7, b"\xff")
        out.append((t0 + 0.05 * (k + 1), _id(0xEBFF, sa, 7), bytes([k + 1]) + chunk))
    return out


def truck_frames(run: TruckRun, trip: TruckTrip, truck: Truck = Truck(), dbc: Path = TRUCK_DBC) -> Frames:
    """Every frame of the trip, time-ordered (see the module docstring)."""
    import cantools

    from ..io.dbc import MessagePlan
    from ..io.dbc_encode import encode

    rng = np.random.default_rng(trip.seed + 2000)
    db = cantools.database.load_file(str(dbc))
    dur = float(run.t[-1])
    fs = run.fs_hz
    n = run.t.size
    v_bus = run.v / (1 + trip.radius_error)  # the nominal radius: the bus's speed is off by the radius error
    kmh = 3.6 * v_bus
    out_rpm = v_bus / truck.wheel_radius_m * truck.final_drive * 30 / np.pi
    ratio = np.array([truck.gear_ratios[int(g) - 1] if g >= 1 else 0.0 for g in run.gear])
    imu_bias = rng.uniform(-0.05, 0.05)
    gnss_walk = np.cumsum(rng.normal(0, 0.05 * np.sqrt(1 / fs), n))
    weight_bias = rng.uniform(-0.03, 0.03)
    groups = [  # (message, sender, period s, priority, signals at the physics rate)
        ("EEC1", "engine", 0.02, 3, {"ActualEngPercentTorque": run.ecu_torque_pct,
                                     "DriversDemandEngPercentTorque": run.driver_demand_pct, "EngSpeed": run.rpm,
                                     "EngTorqueMode": np.zeros(n), "SrcAddrssOfCtrllngDvcForEngCtrl": np.zeros(n)}),
        ("EEC3", "engine", 0.25, 6, {"NominalFrictionPercentTorque": run.friction_pct,
                                     "EngDesiredOperatingSpeed": np.full(n, truck.idle_rpm)}),
        ("CCVS1", "engine", 0.1, 6, {"WheelBasedVehicleSpeed": kmh, "BrakeSwitch": run.brake,
                                     "ClutchSwitch": run.shifting, "ParkingBrakeSwitch": (run.v < 0.01).astype(float)}),
        ("ERC1", "engine_brake", 0.1, 6, {"ActualRetarderPercentTorque": run.engine_brake_pct}),
        ("ERC1", "retarder", 0.1, 6, {"ActualRetarderPercentTorque": run.retarder_pct}),
        ("ETC1", "transmission", 0.01, 3, {"TransOutputShaftSpeed": out_rpm, "TransShiftInProcess": run.shifting,
                                           "TransDrivelineEngaged": 1 - run.shifting}),
        ("ETC2", "transmission", 0.1, 6, {"TransCurrentGear": run.gear, "TransSelectedGear": run.gear,
                                          "TransActualGearRatio": ratio}),
        ("EBC1", "brakes", 0.1, 6, {"BrakePedalPosition": 40.0 * run.brake}),
        ("HRW", "brakes", 0.02, 6, {f"{a}AxleLeftWheelSpeed": kmh for a in ("Front", "Rear")}
         | {f"{a}AxleRightWheelSpeed": kmh for a in ("Front", "Rear")}),
        ("VDS", "navigation", 1.0, 6, {"Altitude": run.altitude + gnss_walk + rng.normal(0, 1.5, n),
                                       "NavigationBasedVehicleSpeed": 3.6 * run.v + rng.normal(0, 0.2, n)}),
    ]
    if trip.has_imu:
        groups.append(("VDC2", "brakes", 0.01, 2, {
            "LongitudinalAcceleration": run.a + 9.80665 * np.sin(run.grade) + imu_bias + rng.normal(0, 0.05, n)}))
    if trip.reports_weight:
        groups.append(("CVW", "suspension", 1.0, 6, {
            "GrossCombinationVehicleWeight": run.mass * (1 + weight_bias) + rng.normal(0, 100, n),
            "PoweredVehicleWeight": np.full(n, 7500.0)}))
    ts, ids, datas = [], [], []
    for name, sender, period, prio, values in groups:
        msg = db.get_message_by_name(name)
        plan = MessagePlan.from_cantools(msg)
        tm = np.arange(rng.uniform(0, period), dur, period) + rng.uniform(0, 0.05 * period, 1)
        idx = np.clip(np.round(tm * fs).astype(int), 0, n - 1)
        vals = {k: np.asarray(v, float)[idx] for k, v in values.items()}
        payload = encode(plan, vals, tm.size)
        # signals the sender does not fill are "not available" (J1939: all ones)
        filled = np.zeros(plan.length * 8, bool)
        for s in msg.signals:
            if s.name in vals:
                filled[s.start:s.start + s.length] = True
        fill = np.packbits(~filled, bitorder="little")
        payload = payload | fill[None, :]
        pgn = (msg.frame_id >> 8) & 0x3FFFF
        ts.append(tm)
        ids.append(np.full(tm.size, _id(pgn, SOURCES[sender], prio), np.uint32))
        datas.extend(bytes(r) for r in payload)
    # EC1 every second and RC of the engine brake and the retarder every 5 s, as BAM sessions
    ec1, rc = db.get_message_by_name("EC1"), db.get_message_by_name("RC")
    ec1_bytes = ec1.encode({s.name: (truck.engine_reference_torque_nm if s.name == "EngReferenceTorque" else
                                     (s.minimum or 0)) for s in ec1.signals}, strict=False)
    sessions = []
    for t0 in np.arange(0.5, dur - 1, 1.0):
        sessions += _bam(ec1_bytes, 0xFEE3, SOURCES["engine"], float(t0))
    for who, ref in (("engine_brake", truck.engine_brake_reference_torque_nm),
                     ("retarder", truck.retarder_reference_torque_nm)):
        rc_bytes = rc.encode({s.name: (ref if s.name == "ReferenceRetarderTorque" else (s.minimum or 0))
                              for s in rc.signals}, strict=False)
        for t0 in np.arange(0.7, dur - 1, 5.0):
            sessions += _bam(rc_bytes, 0xFEE1, SOURCES[who], float(t0))
    if sessions:
        ts.append(np.array([s[0] for s in sessions]))
        ids.append(np.array([s[1] for s in sessions], np.uint32))
        datas.extend(s[2] for s in sessions)
    t_all = np.concatenate(ts)
    order = np.argsort(t_all, kind="stable")
    t_ns = np.round(t_all[order] * 1e9).astype(np.int64)
    fid = np.concatenate(ids)[order]
    truth = dict(run.truth)
    truth.update(has_imu=trip.has_imu, reports_weight=trip.reports_weight)
    return Frames(t_ns, fid, np.ones(fid.size, bool), np.array([len(datas[i]) > 8 for i in order]),
                  [datas[i] for i in order], truth)


def write_candump_fast(frames: Frames, path: Path, start_s: float = 1_767_225_600.0) -> None:
    """``candump -L`` lines, the format ``write_candump`` writes through python-can, 2.5x faster
    (3.7 s per million frames against 9.0: ``benchmarks/bench_candump_writer.py``), which a
    benchmark of 36 truck hours notices; python-can's reader reads them back (tests)."""
    t = start_s + frames.t_ns / 1e9
    with open(path, "w") as f:
        for ti, fid, ext, d in zip(t.tolist(), frames.can_id.tolist(), frames.extended.tolist(), frames.data):
            ident = f"{fid:08X}" if ext else f"{fid:03X}"
            f.write(f"({ti:.6f}) can0 {ident}#{d.hex().upper()}\n")


def write_truck_trip(out_dir: Path, seed: int, minutes: float | None = None, gross_kg: float | None = None,
                     change_payload: bool | None = None, has_imu: bool = True) -> list[Path]:
    """``vehest simulate-truck``: one random truck trip (``TruckTrip.random``) as a candump log of
    its J1939 bus and ``<name>.truth.json`` (masses: the final total, the trip's mean, the payload
    changes), which ``vehest estimate`` finds beside the log."""
    import json

    from ..io.tripfile import atomic_write_bytes
    from .truck import simulate_truck

    trip = TruckTrip.random(seed, minutes=minutes, change_payload=change_payload, gross_kg=gross_kg)
    trip.has_imu = has_imu
    run = simulate_truck(trip)
    frames = truck_frames(run, trip)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    log = out_dir / f"truck_{seed}.log"
    atomic_write_bytes(log, lambda tmp: write_candump_fast(frames, Path(tmp)))
    truth = dict(frames.truth, masses={"total_kg": float(run.mass[-1]), "mean_total_kg": float(run.mass.mean())})
    tp = out_dir / f"truck_{seed}.truth.json"
    atomic_write_bytes(tp, lambda tmp: Path(tmp).write_text(json.dumps(truth, indent=1)))
    return [log, tp]
