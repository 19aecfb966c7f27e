"""Scenarios: what to drive, over what, with which vehicle and sensors; and running them.

A scenario YAML (``configs/scenarios/*.yaml``)::

    name: mixed_ride
    vehicle: {preset: altima, sprung_mass_kg: 1296, payload_kg: 0, payload_x_m: 0}
    route:                              # driven in order
      - {terrain: smooth_asphalt, length_m: 400, speed_kmh: 50}
      - {terrain: gravel, length_m: 300, speed_kmh: 35}
    events: [{type: pothole, at_m: 150}, {type: speed_bump, at_m: 520}]
    stops: [{at_m: 650, duration_s: 8}]
    grade: [[0, 0], [300, 4], [700, -2]]   # (distance m, percent), piecewise linear
    turns: [{at_m: 200, length_m: 60, radius_m: 80, direction: left}]
    sensors: {accel_noise: 0.05, accel_bias: 0.1, wheel_speed_scale_error: 0.01,
              torque_gain_error: 0.03, can_delay_ms: [50, 20], jitter: 0.05}
    physics_hz: 1000
    formats: [blf]

A ``set:`` of such trips (each a mapping that overrides the top level) makes a labelled
terrain set: one log per trip and ``labels.csv`` (``file,t_start,t_end,label``, seconds
since each log's first frame, when the *front* axle is on each patch: the wheel a terrain
classifier listens to by default).

Pipeline per trip: the driver and powertrain drive the route (``drive``, 100 Hz), the road
is built along it (``road``), the full car rides it at ``physics_hz`` with the front wheels
at distance x and the rear ones at x - L (``fullcar``), the sensors sample and the CAN bus
frames it (``canbus``), the writers write it, ``truth.json`` records what was simulated.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from .. import yamlsafe
from ..config import read_small_text
from ..errors import ConfigError
from .vehicle import PRESETS, G, preset

DEMO_DBC = Path(__file__).resolve().parents[2] / "configs" / "vehest_demo.dbc"


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class VehicleSpec(_Strict):
    preset: str = "altima"
    sprung_mass_kg: float | None = Field(None, gt=0)
    payload_kg: float = Field(0.0, ge=0)
    payload_x_m: float = 0.0
    overrides: dict[str, float] = Field(default_factory=dict)


class Segment(_Strict):
    terrain: str
    length_m: float = Field(gt=0)
    speed_kmh: float = Field(gt=0, le=120)


class Event(_Strict):
    type: Literal["pothole", "speed_bump", "rail_crossing", "bump"]
    at_m: float = Field(ge=0)
    height_m: float | None = None
    length_m: float | None = None
    sides: Literal["both", "left", "right"] | None = None


class Stop(_Strict):
    at_m: float = Field(ge=0)
    duration_s: float = Field(ge=0)


class Turn(_Strict):
    at_m: float = Field(ge=0)
    length_m: float = Field(gt=0)
    radius_m: float = Field(gt=5)
    direction: Literal["left", "right"] = "left"


class Sensors(_Strict):
    accel_noise: float = Field(0.05, ge=0)  # m/s^2 rms
    accel_bias: float = Field(0.1, ge=0)  # m/s^2, each accelerometer's bias drawn in +-
    imu_noise: float = Field(0.02, ge=0)
    wheel_speed_scale_error: float = Field(0.01, ge=0)  # each wheel's radius error drawn in +-
    torque_gain_error: float = 0.0  # reported engine and wheel torque = (1 + e) * true
    can_delay_ms: tuple[float, float] = (0.0, 0.0)  # powertrain messages: mean, sd
    jitter: float = Field(0.05, ge=0, le=0.5)
    body_accel_x_m: float = Field(0.0, ge=-3, le=3)  # the body accelerometer this far ahead of the c.g.
    mount_resonance_hz: float = Field(0.0, ge=0, le=2000)  # wheel accelerometers' bracket resonance (0: rigid)
    mount_q: float = Field(8.0, gt=0.5, le=50)
    accel_lowpass_hz: float = Field(0.0, ge=0, le=5000)  # wheel accelerometers' own low-pass (a MEMS DLPF; 0: none)
    imu_bias_mps2: float = Field(0.0, ge=-1, le=1)  # the IMU's longitudinal offset (bias, mounting pitch)


class Trip(_Strict):
    name: str = "trip"
    vehicle: VehicleSpec = Field(default_factory=VehicleSpec)
    route: list[Segment]
    events: list[Event] = Field(default_factory=list)
    stops: list[Stop] = Field(default_factory=list)
    grade: list[tuple[float, float]] = Field(default_factory=list)
    turns: list[Turn] = Field(default_factory=list)
    sensors: Sensors = Field(default_factory=Sensors)
    physics_hz: float = Field(1000.0, ge=200, le=5000)
    formats: list[Literal["blf", "asc", "mcap"]] = Field(default_factory=lambda: ["blf"])
    messages: list[str] | None = Field(None, description="send only these DBC messages (default: all)")
    seed: int = 0
    terrain_families: bool = Field(False, description="each segment a member of its terrain's family, some "
                                   "with a patch of another surface (sim/road.py FAMILIES)")


class Scenario(_Strict):
    name: str = "scenario"
    trip: Trip | None = None
    set: list[dict] | None = None
    base: dict = Field(default_factory=dict)


# fields added after the sample logs were made: left out of the truth at their defaults, so a
# scenario that does not use them gives the same truth.json as before
LATER_SENSOR_FIELDS = {"body_accel_x_m": 0.0, "mount_resonance_hz": 0.0, "mount_q": 8.0, "imu_bias_mps2": 0.0,
                       "accel_lowpass_hz": 0.0}
LATER_TRIP_FIELDS = {"terrain_families": False}


def _mounted(accel: np.ndarray, s: Sensors, fs: float) -> np.ndarray:
    """What an accelerometer on a bracket with a resonance ``f0`` and quality ``Q`` reports:
    ``H(s) = w0^2 / (s^2 + w0 s / Q + w0^2)`` (bilinear transform at the physics rate, ``w0``
    prewarped); then, with ``accel_lowpass_hz``, the sensor's own digital low-pass (a MEMS
    accelerometer's DLPF, which keeps what lies above half its output rate from aliasing when
    the bus samples it): a 2nd-order Butterworth at that corner, causal, at the physics rate."""
    from scipy.signal import bilinear, butter, lfilter

    out = accel
    if s.mount_resonance_hz:
        w0 = 2 * fs * np.tan(np.pi * min(s.mount_resonance_hz, 0.45 * fs) / fs)  # prewarped: the peak stays at f0
        b, a = bilinear([w0 * w0], [1.0, w0 / s.mount_q, w0 * w0], fs)
        out = lfilter(b, a, out - out[0]) + out[0]
    if s.accel_lowpass_hz:
        b, a = butter(2, min(s.accel_lowpass_hz, 0.45 * fs) / (fs / 2))
        out = lfilter(b, a, out - out[0]) + out[0]
    return out


def _dump(model: BaseModel, later: dict) -> dict:
    out = model.model_dump()
    for k, default in later.items():
        if out.get(k) == default:
            out.pop(k)
    return out


def load_scenario(path: str | Path) -> list[Trip]:
    """The trips of a scenario file (one, or the ``set:``), validated."""
    path = Path(path)
    raw = yamlsafe.load(read_small_text(path, "scenario"), str(path))
    if not isinstance(raw, dict):
        raise ConfigError(f"{path}: a scenario is a mapping (name, vehicle, route, ...)")
    trips = []
    items = raw.pop("set", None)
    try:
        if items is None:
            trips.append(Trip.model_validate(raw))
        else:
            for i, item in enumerate(items):
                merged = {**raw, **item}
                if "name" not in item:
                    merged["name"] = f"{raw.get('name', 'trip')}_{i:02d}"
                trips.append(Trip.model_validate(merged))
    except ValidationError as exc:
        from ..config import _format_validation_error

        raise ConfigError(_format_validation_error(exc, str(path))) from None
    for t in trips:
        if t.vehicle.preset not in PRESETS:
            raise ConfigError(f"{path}: vehicle.preset: unknown '{t.vehicle.preset}' (known: {', '.join(PRESETS)})")
        from .road import TERRAIN_SPECS

        for seg in t.route:
            if seg.terrain not in TERRAIN_SPECS:
                raise ConfigError(f"{path}: route: unknown terrain '{seg.terrain}' (known: {', '.join(TERRAIN_SPECS)})")
    return trips


def _vehicle(spec: VehicleSpec):
    over = dict(spec.overrides)
    if spec.sprung_mass_kg is not None:
        over["sprung_mass_kg"] = spec.sprung_mass_kg
    v = preset(spec.preset, **over)
    return v.with_payload(spec.payload_kg, spec.payload_x_m)


def simulate_trip(trip: Trip, seed: int):
    """Run one trip: returns (frames, truth, signals) where ``signals`` are the true
    physical signals at the physics rate (for tests and reports)."""
    import cantools

    from .canbus import bus_frames
    from .drive import simulate_drive
    from .fullcar import simulate_ride
    from .road import build_road, make_impulse

    rng = np.random.default_rng(seed)
    v = _vehicle(trip.vehicle)
    length = sum(s.length_m for s in trip.route)
    bounds = np.cumsum([0.0] + [s.length_m for s in trip.route])
    speeds = [s.speed_kmh / 3.6 for s in trip.route]

    def target(x: float) -> float:
        i = int(np.searchsorted(bounds, x, side="right") - 1)
        return speeds[min(max(i, 0), len(speeds) - 1)]

    drive = simulate_drive(v, target, [s.model_dump() for s in trip.stops], [tuple(g) for g in trip.grade],
                           [t.model_dump() for t in trip.turns], length)
    # road along the route, long enough for the rear axle and the last metres
    events = [make_impulse(e.type, e.at_m, rng, e.height_m, e.length_m, e.sides) for e in trip.events]
    road = build_road([{"terrain": s.terrain, "length_m": s.length_m} for s in trip.route] +
                      [{"terrain": trip.route[-1].terrain, "length_m": 20.0}], 0.01, rng, events=events,
                      families=trip.terrain_families)
    fs = trip.physics_hz
    duration = float(drive.t[-1])
    t = np.arange(int(duration * fs)) / fs
    x = np.interp(t, drive.t, drive.x)
    vel = np.interp(t, drive.t, drive.v)
    acc = np.interp(t, drive.t, drive.a)
    kappa = np.interp(t, drive.t, drive.curvature)
    L = v.wheelbase_m
    lf, rf = road.heights(x + L, v.contact_patch_m)  # the front axle is a wheelbase ahead of the rear
    lr, rr_ = road.heights(x, v.contact_patch_m)
    heights = np.stack([lf, rf, lr, rr_], axis=1)
    rates = np.gradient(heights, 1.0 / fs, axis=0)
    ride = simulate_ride(v, heights, rates, fs, accel_x=acc, accel_y=vel ** 2 * kappa)
    s = trip.sensors

    def noisy(sig, sd, bias=0.0):
        return sig + bias + rng.normal(0.0, sd, sig.size)

    biases = rng.uniform(-s.accel_bias, s.accel_bias, 5)
    scale = 1 + rng.uniform(-s.wheel_speed_scale_error, s.wheel_speed_scale_error, 4)
    grade = np.interp(t, drive.t, drive.grade)
    half_track = v.track_m / 2
    wheel_v = [vel * (1 - kappa * half_track), vel * (1 + kappa * half_track)] * 2
    i_of = lambda arr: np.interp(t, drive.t, arr)  # noqa: E731
    gear = drive.gear[np.clip(np.searchsorted(drive.t, t, side="right") - 1, 0, drive.t.size - 1)].astype(float)
    physical = {
        "SUSP_ACCEL": {"AccZ_Body": noisy(ride.accel_body + s.body_accel_x_m * np.gradient(ride.pitch_rate, 1 / fs),
                                          s.accel_noise, biases[0]),
                       **{f"AccZ_{c}": noisy(_mounted(ride.accel_wheel[:, i], s, fs), s.accel_noise, biases[i + 1])
                          for i, c in enumerate(("FL", "FR", "RL", "RR"))}},
        "IMU_DATA": {"AccX": noisy(acc + G * np.sin(grade) + G * ride.pitch, s.imu_noise, s.imu_bias_mps2),
                     "AccY": noisy(vel ** 2 * kappa - G * ride.roll, s.imu_noise),
                     "YawRate": np.degrees(noisy(vel * kappa, 0.002)), "ImuTemp": 25.0 + 0 * t},
        "IMU_RATES": {"PitchRate": np.degrees(noisy(ride.pitch_rate, 0.002)),
                      "RollRate": np.degrees(noisy(ride.roll_rate, 0.002)), "AccZ_Imu": noisy(ride.accel_body, 0.02)},
        "WHEEL_SPEEDS": {f"WhlSpd_{c}": wheel_v[i] * scale[i] * 3.6 for i, c in enumerate(("FL", "FR", "RL", "RR"))},
        "ENGINE_EEC1": {"EngTorqueMode": 1 + 0 * t, "DriverDemandPct": i_of(drive.throttle) * 100,
                        "EngTorque": i_of(drive.engine_torque) * (1 + s.torque_gain_error),
                        "EngSpeed": i_of(drive.engine_rpm), "EngSourceAddr": 0 * t},
        "VEHICLE_CCVS": {"VehSpeed": vel * 3.6 * float(np.mean(scale[2:])), "BrakeSwitch": np.round(i_of(drive.brake)),
                         "ClutchSwitch": np.round(i_of(drive.clutch)), "ParkBrake": (vel < 0.01).astype(float),
                         "CruiseActive": 0 * t},
        "TRANSMISSION": {"Gear": gear, "ShiftActive": np.round(i_of(drive.clutch)), "TransTemp": 75 + 0 * t},
        "STEERING": {"SteerAngle": np.degrees(v.steering_ratio * np.arctan(L * kappa)) + rng.normal(0, 0.05, t.size),
                     "SteerRate": np.degrees(np.gradient(v.steering_ratio * np.arctan(L * kappa), 1 / fs))},
        "BRAKE": {"BrakePressure": i_of(drive.brake_force) / 60.0, "BrakePedal": np.round(i_of(drive.brake)),
                  "AbsActive": 0 * t},
        # the ECU derives the wheel torque from its engine torque model: the same gain error
        "WHEEL_TORQUE": {"WheelTorque": i_of(drive.wheel_torque) * (1 + s.torque_gain_error)},
    }

    def diag(name, tm):
        if name != "DIAG_MUX":
            return None
        return {"DiagPage": np.arange(tm.size) % 3, "BatteryVoltage": 13.9 + 0 * tm, "CoolantTemp": 90 + 0 * tm,
                "Odometer": 54321.0 + np.interp(tm, drive.t, drive.x) / 1000, "AmbientTemp": 15 + 0 * tm,
                "FuelLevel": 55 + 0 * tm}

    extra = diag
    if trip.messages is not None:  # a vehicle that sends fewer messages
        physical = {k: v_ for k, v_ in physical.items() if k in trip.messages}
        extra = diag if "DIAG_MUX" in trip.messages else None
    delay = (s.can_delay_ms[0] / 1000, s.can_delay_ms[1] / 1000)
    db = cantools.database.load_file(str(DEMO_DBC))
    frames = bus_frames(db, fs, physical, duration, rng, jitter=s.jitter,
                        delays_s={m: delay for m in ("ENGINE_EEC1", "TRANSMISSION", "WHEEL_TORQUE")}, extra=extra)
    t_of_x = lambda xx: float(np.interp(xx, drive.x, drive.t))  # noqa: E731
    # t_start/t_end: the rear axle on the patch; *_front: the front axle (the wheels a front
    # accelerometer sits on reach each patch a wheelbase earlier)
    segments = [{**seg, "t_start": t_of_x(seg["x_start_m"]), "t_end": t_of_x(seg["x_end_m"]),
                 "t_start_front": t_of_x(max(seg["x_start_m"] - L, 0.0)), "t_end_front": t_of_x(seg["x_end_m"] - L)}
                for seg in road.segments[:len(trip.route)]]
    truth = {
        "schema": "vehest.truth/1", "name": trip.name, "seed": seed, "duration_s": duration,
        "distance_m": float(drive.x[-1]), "physics_hz": fs,
        "vehicle": v.as_dict(), "masses": {"sprung_kg": v.sprung_mass_kg, "total_kg": v.total_mass_kg,
                                           "payload_kg": trip.vehicle.payload_kg,
                                           "payload_x_m": trip.vehicle.payload_x_m,
                                           "unsprung_kg": v.unsprung_total_kg},
        "damping": {"front_nspm": [v.damper_front_comp, v.damper_front_reb],
                    "rear_nspm": [v.damper_rear_comp, v.damper_rear_reb],
                    "equivalent_total_nspm": float(np.mean([v.damper_front_comp, v.damper_front_reb]) * 2
                                                   + np.mean([v.damper_rear_comp, v.damper_rear_reb]) * 2)},
        "terrain_segments": segments,
        "impulses": [{"type": e.kind, "x_m": e.x_m, "t_front_s": t_of_x(e.x_m - L), "t_rear_s": t_of_x(e.x_m),
                      "height_m": e.height_m, "length_m": e.length_m, "sides": e.sides} for e in road.impulses],
        "grade": [{"x_m": g[0], "percent": g[1]} for g in trip.grade],
        "turns": [tt.model_dump() for tt in trip.turns], "stops": [st.model_dump() for st in trip.stops],
        "sensors": {**_dump(s, LATER_SENSOR_FIELDS), "accel_biases": biases.tolist(),
                    "wheel_speed_scales": scale.tolist()},
        "lift_off_fraction": float(ride.lift_off.any(axis=1).mean()),
        "scenario": {**_dump(trip, LATER_TRIP_FIELDS), "sensors": _dump(s, LATER_SENSOR_FIELDS)},
    }
    imu = physical.get("IMU_DATA"), physical.get("IMU_RATES")
    frames.truth = {"duration_s": duration, "seed": seed}
    if imu[0] is not None and imu[1] is not None:  # the IMU topic of MCAP recordings
        frames.truth["imu"] = {"t": t, "ax": imu[0]["AccX"], "ay": imu[0]["AccY"], "az": imu[1]["AccZ_Imu"],
                               "wx": np.radians(imu[1]["RollRate"]), "wy": np.radians(imu[1]["PitchRate"]),
                               "wz": np.radians(imu[0]["YawRate"])}
    signals = {"t": t, "speed": vel, "accel": acc, "ride": ride, "drive": drive, "road": road, "grade": grade}
    return frames, truth, signals


def run_scenario(path: str | Path, out_dir: str | Path, seed: int | None = None,
                 formats: list[str] | None = None, status=None) -> list[Path]:
    """Simulate every trip of a scenario into ``out_dir``; returns the files written.
    ``status(text)``: called as each trip is simulated and each file written (the CLI's
    spinner line)."""
    from ..io.tripfile import atomic_write_bytes
    from .writers import write_asc, write_blf, write_mcap

    trips = load_scenario(path)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    writers = {"blf": write_blf, "asc": write_asc, "mcap": write_mcap}
    written, labels = [], []
    say = status or (lambda text: None)
    for i, trip in enumerate(trips):
        trip_seed = (trip.seed if seed is None else seed) * 1000 + i
        of = f" {i + 1}/{len(trips)}" if len(trips) > 1 else ""
        say(f"simulating trip{of} {trip.name}: the full-car model at {trip.physics_hz:g} Hz")
        frames, truth, _ = simulate_trip(trip, trip_seed)
        for fmt in formats or trip.formats:
            target = out_dir / f"{trip.name}.{fmt}"
            say(f"trip{of} {trip.name}: writing {target.name}")
            atomic_write_bytes(target, lambda tmp, fmt=fmt: writers[fmt](frames, Path(tmp)))
            written.append(target)
        truth_path = out_dir / (f"{trip.name}.truth.json" if len(trips) > 1 else "truth.json")
        atomic_write_bytes(truth_path, lambda tmp: Path(tmp).write_text(json.dumps(truth, indent=1)))
        written.append(truth_path)
        first = frames.t_ns.min() / 1e9
        for seg in truth["terrain_segments"]:
            for fmt in formats or trip.formats:
                labels.append((f"{trip.name}.{fmt}", round(max(seg["t_start_front"] - first, 0.0), 3),
                               round(seg["t_end_front"] - first, 3), seg["label"]))
    if len(trips) > 1:
        def write_labels(tmp):
            with open(tmp, "w", newline="") as f:
                w = csv.writer(f)
                w.writerow(["file", "t_start", "t_end", "label"])
                w.writerows(labels)

        atomic_write_bytes(out_dir / "labels.csv", write_labels)
        written.append(out_dir / "labels.csv")
    return written
