"""One trip through the terrain chain: wheel acceleration and speed -> road profile ->
spatial profile -> impulses -> segment features (no classifier, no I/O)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError, MissingChannelError
from .features import FeatureSettings, trip_segments
from .impulses import Impulse, detect, events, remove
from .quarter_car import QuarterCar, road_profile
from .spatial import SpatialProfile, spatial_profile


@dataclass(frozen=True)
class ImpulseSettings:
    enabled: bool = True
    short_m: float = 1.0
    long_m: float = 16.0
    threshold: float = 3.0
    grow_m: float = 0.2


@dataclass
class TripTerrain:
    profile: SpatialProfile
    impulses: list[Impulse]
    X: np.ndarray
    info: list[tuple]  # (t_start, t_end, x_start_m, x_end_m, speed, reason)


def quarter_car(params: dict) -> QuarterCar:
    qc = params.get("quarter_car")
    if not qc:
        raise ConfigError("vehicle: terrain classification needs vehicle.quarter_car {sprung_kg, unsprung_kg, "
                          "spring_npm, damper_nspm, tyre_npm, tyre_damping_nspm} (or vehicle.preset)")
    try:
        return QuarterCar(**{k: float(v) for k, v in qc.items()})
    except TypeError as exc:
        raise ConfigError(f"vehicle.quarter_car: {exc}") from None


def analyse(cols: dict, fs_hz: float, qc: QuarterCar, fs: FeatureSettings, imp: ImpulseSettings,
            channel: str = "accel_z_fl") -> TripTerrain:
    missing = [c for c in (channel, "speed") if c not in cols]
    if missing:
        raise MissingChannelError(f"terrain: needs {' and '.join(missing)} (a wheel-carrier accelerometer and the "
                                  "speed); map it in the config's channels:")
    speed = np.asarray(cols["speed"], float)
    if not np.nanmax(np.abs(speed), initial=0.0) > fs.min_speed_mps:
        raise MissingChannelError(f"terrain: the vehicle never moves faster than {fs.min_speed_mps:g} m/s in this "
                                  "trip (stationary): nothing to classify")
    height = road_profile(np.asarray(cols[channel], float), fs_hz, qc, fs.highpass_hz)
    prof = spatial_profile(np.asarray(cols["t"], float), height, speed, fs.dx, fs.min_speed_mps)
    found: list[Impulse] = []
    z, index = prof.z, None
    if imp.enabled:
        mask, ratio = detect(prof.z, fs.dx, imp.short_m, imp.long_m, imp.threshold, imp.grow_m)
        found = events(mask, prof.z, ratio, prof.x, prof.t)
        z, index = remove(prof.z, mask)
    X, info = trip_segments(prof, fs, z, index)
    return TripTerrain(prof, found, X, info)
