"""One trip through the terrain chain: wheel acceleration and speed -> road profile ->
spatial profile -> impulses -> segment features (no classifier, no I/O)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError, MissingChannelError
from .features import FeatureSettings, axle_pairs, trip_segments
from .impulses import Impulse, detect, events, remove
from .quarter_car import QuarterCar, road_profile
from .spatial import SpatialProfile, spatial_profiles


@dataclass(frozen=True)
class ImpulseSettings:
    enabled: bool = True
    short_m: float = 1.0
    long_m: float = 16.0
    threshold: float = 3.0
    grow_m: float = 0.2
    min_event_m: float = 0.01  # peak-to-peak height below which a cut is not reported as an event


@dataclass
class TripTerrain:
    profile: SpatialProfile
    impulses: list[Impulse]
    X: np.ndarray
    info: list[tuple]  # (t_start, t_end, x_start_m, x_end_m, speed, reason)
    # speed factor -> the coherence columns of X's rows as if driven that much faster (training's copies)
    coherence_at: dict = field(default_factory=dict)


def quarter_car(vehicle) -> QuarterCar:
    """The vehicle's quarter car (``vehicle.quarter_car``, validated at load)."""
    qc = vehicle.quarter_car
    if qc is None:
        raise ConfigError("vehicle: terrain classification needs vehicle.quarter_car {sprung_kg, unsprung_kg, "
                          "spring_npm, damper_nspm, tyre_npm, tyre_damping_nspm} (or vehicle.preset)")
    return QuarterCar(**qc.model_dump())


def _map(fn, items):
    items = list(items)
    if len(items) < 2:
        return [fn(i) for i in items]
    import os
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(min(len(items), os.cpu_count() or 1)) as ex:
        return list(ex.map(fn, items))


def analyse(cols: dict, fs_hz: float, qc: QuarterCar, fs: FeatureSettings, imp: ImpulseSettings,
            channel: str | list[str] = "accel_z_fl", copy_factors=()) -> TripTerrain:
    """Profile, impulses and segment features of one trip.  With several wheel channels the
    wheels share one distance axis: impulses are cut where any wheel has one, and each
    segment's features are the mean over the wheels (left and right tracks are independent
    realisations of the same terrain, so the mean halves the spectral estimate's variance),
    plus, when ``fs.coherence``, the left-right coherence of each axle (``features``), and with
    ``copy_factors`` that coherence as if driven so many times faster (``TripTerrain.coherence_at``)."""
    chans = [channel] if isinstance(channel, str) else list(channel)
    missing = [c for c in (*chans, "speed") if c not in cols]
    if missing:
        raise MissingChannelError(f"terrain: needs {' and '.join(missing)} (a wheel-carrier accelerometer and the "
                                  "speed); map it in the config's channels:")
    speed = np.asarray(cols["speed"], float)
    if not np.nanmax(np.abs(speed), initial=0.0) > fs.min_speed_mps:
        raise MissingChannelError(f"terrain: the vehicle never moves faster than {fs.min_speed_mps:g} m/s in this "
                                  "trip (stationary): nothing to classify")
    t = np.asarray(cols["t"], float)
    # per-wheel work in threads: the FFTs and ufuncs release the GIL (about 10 % faster on 2 cores)
    heights = np.column_stack(_map(lambda c: road_profile(np.asarray(cols[c], float), fs_hz, qc, fs.highpass_hz),
                                   chans))
    profiles = spatial_profiles(t, heights, speed, fs.dx, fs.min_speed_mps, mapper=_map)
    prof = profiles[0]
    found: list[Impulse] = []
    zs, index = [p.z for p in profiles], None
    if imp.enabled:
        masks, ratios = zip(*_map(lambda p: detect(p.z, fs.dx, imp.short_m, imp.long_m, imp.threshold,
                                                   imp.grow_m), profiles))
        mask = np.logical_or.reduce(masks)
        # events from the front wheels when the trip has them: the rear ones meet the same
        # pothole a wheelbase later (still cut out, not reported twice)
        front = [j for j, c in enumerate(chans) if c.endswith(("_fl", "_fr"))] or list(range(len(chans)))
        with np.errstate(all="ignore"):
            ratio = np.fmax.reduce(np.vstack([ratios[j] for j in front]), axis=0)
            z_max = profiles[front[int(np.argmax([np.nanmax(ratios[j], initial=0) for j in front]))]].z
        found = [e for e in events(np.logical_or.reduce([masks[j] for j in front]), z_max, ratio, prof.x, prof.t)
                 if e.peak_to_peak_m >= imp.min_event_m]
        cut = [remove(z, mask) for z in zs]
        zs, index = [c[0] for c in cut], cut[0][1]
    at = {float(f): None for f in copy_factors}
    X, info = trip_segments(prof, fs, index=index, zs=zs, pairs=axle_pairs(chans), mapper=_map, coherence_at=at)
    return TripTerrain(prof, found, X, info, {f: c for f, c in at.items() if c is not None})
