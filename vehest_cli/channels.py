"""Canonical channels of a TripTable and the unit conversions onto them.

The table of channels is the contract of ``../shared/docs/DESIGN.md`` section 2: every
TripTable column is one of these names, in SI units.  ``kind`` decides how the aligner
resamples a channel: ``continuous`` channels are anti-alias filtered and linearly
interpolated, ``discrete`` ones (gear, pedal switches) are held.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass

G0 = 9.80665  # standard gravity [m/s^2]


@dataclass(frozen=True)
class Channel:
    name: str
    unit: str
    kind: str  # "continuous" | "discrete"
    meaning: str


_CHANNELS = [
    Channel("accel_z_body", "m/s^2", "continuous", "sprung-mass vertical acceleration at the c.g."),
    *(Channel(f"accel_z_{c}", "m/s^2", "continuous", f"unsprung vertical acceleration, {c}")
      for c in ("fl", "fr", "rl", "rr")),
    Channel("pitch_rate", "rad/s", "continuous", "body pitch rate"),
    Channel("roll_rate", "rad/s", "continuous", "body roll rate"),
    Channel("yaw_rate", "rad/s", "continuous", "body yaw rate"),
    Channel("accel_x", "m/s^2", "continuous", "body longitudinal acceleration (IMU)"),
    Channel("accel_y", "m/s^2", "continuous", "body lateral acceleration (IMU)"),
    Channel("speed", "m/s", "continuous", "vehicle longitudinal speed"),
    *(Channel(f"wheel_speed_{c}", "m/s", "continuous", f"wheel speed, {c}")
      for c in ("fl", "fr", "rl", "rr")),
    Channel("wheel_torque", "N m", "continuous", "total driving torque at the wheels"),
    Channel("engine_torque", "N m", "continuous", "engine torque"),
    Channel("engine_speed", "rad/s", "continuous", "engine speed"),
    Channel("gear", "-", "discrete", "engaged gear"),
    Channel("brake", "0/1", "discrete", "brake pedal state"),
    Channel("clutch", "0/1", "discrete", "clutch switch state"),
    Channel("steering_angle", "rad", "continuous", "road-wheel or steering-wheel angle"),
    # heavy vehicles (J1939 parameter groups, SPN numbers from SAE J1939-71)
    Channel("engine_torque_fraction", "-", "continuous",
            "actual (indicated) engine torque / reference torque (EEC1, SPN 513 in %)"),
    Channel("friction_torque_fraction", "-", "continuous",
            "nominal friction torque / reference torque (EEC3, SPN 514 in %)"),
    Channel("engine_reference_torque", "N m", "continuous", "engine reference torque (EC1, SPN 544)"),
    Channel("engine_brake_torque_fraction", "-", "continuous",
            "engine brake (engine retarder) torque / its reference, negative when braking (ERC1 from SA 15)"),
    Channel("engine_brake_reference_torque", "N m", "continuous", "engine brake reference torque (RC from SA 15)"),
    Channel("retarder_torque_fraction", "-", "continuous",
            "driveline retarder torque / its reference, negative when braking (ERC1, SPN 520, from SA 16)"),
    Channel("retarder_reference_torque", "N m", "continuous", "driveline retarder reference torque (RC, SPN 556)"),
    Channel("gear_ratio", "-", "discrete", "actual gearbox ratio, input / output speed (ETC2, SPN 526); held"),
    Channel("output_shaft_speed", "rad/s", "continuous", "gearbox output shaft speed (ETC1, SPN 191)"),
    Channel("altitude", "m", "continuous", "height above sea level from a GNSS receiver (J1939 VDS, SPN 580)"),
    Channel("vehicle_weight_reported", "kg", "continuous",
            "gross combination weight the vehicle reports, from air-suspension pressure (CVW, SPN 1760)"),
]

CANONICAL: dict[str, Channel] = {c.name: c for c in _CHANNELS}


ALIASES = {"velocity": "speed", "v": "speed", "ax": "accel_x", "long_accel": "accel_x", "yaw": "yaw_rate",
           "torque": "wheel_torque", "rpm": "engine_speed", "alt": "altitude", "elevation": "altitude"}


def suggestions(name: str, n: int = 3) -> list[str]:
    """Canonical channels a user may have meant by ``name``: an alias; a canonical name that is
    one of its words (``vehicle_speed`` -> ``speed``, where spelling alone says
    ``engine_speed``); then the closest spellings.  Names it begins come first
    (``wheel_speed`` -> ``wheel_speed_fl``)."""
    key = name.strip().lower().replace("-", "_").replace(" ", "_")
    out = [c for c in CANONICAL if c.startswith(key + "_")]  # wheel_speed -> wheel_speed_fl ...
    out += [ALIASES[key]] if key in ALIASES else []
    words = key.split("_")
    out += [c for c in CANONICAL if c in words]
    out += difflib.get_close_matches(key, list(CANONICAL), n=n)
    return list(dict.fromkeys(c for c in out if c != name))[:n]


def canonical(name: str) -> Channel:
    """Return the canonical channel ``name`` or raise ``KeyError`` naming the closest ones."""
    try:
        return CANONICAL[name]
    except KeyError:
        close = suggestions(name)
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        raise KeyError(f"unknown canonical channel '{name}'{hint}") from None


# unit -> (SI unit, factor, offset): si = value * factor + offset
UNITS: dict[str, tuple[str, float, float]] = {
    # dimensionless / already SI
    "-": ("-", 1.0, 0.0),
    "": ("-", 1.0, 0.0),
    "0/1": ("0/1", 1.0, 0.0),
    "bool": ("0/1", 1.0, 0.0),
    # speed
    "m/s": ("m/s", 1.0, 0.0),
    "km/h": ("m/s", 1.0 / 3.6, 0.0),
    "kph": ("m/s", 1.0 / 3.6, 0.0),
    "mph": ("m/s", 0.44704, 0.0),
    "kn": ("m/s", 1852.0 / 3600.0, 0.0),
    # acceleration
    "m/s^2": ("m/s^2", 1.0, 0.0),
    "m/s2": ("m/s^2", 1.0, 0.0),
    "g": ("m/s^2", G0, 0.0),
    "mg": ("m/s^2", G0 / 1000.0, 0.0),
    "ft/s^2": ("m/s^2", 0.3048, 0.0),
    # angle
    "rad": ("rad", 1.0, 0.0),
    "deg": ("rad", math.pi / 180.0, 0.0),
    # angular rate
    "rad/s": ("rad/s", 1.0, 0.0),
    "deg/s": ("rad/s", math.pi / 180.0, 0.0),
    "rpm": ("rad/s", 2.0 * math.pi / 60.0, 0.0),
    # torque
    "N m": ("N m", 1.0, 0.0),
    "Nm": ("N m", 1.0, 0.0),
    "N*m": ("N m", 1.0, 0.0),
    "kN m": ("N m", 1000.0, 0.0),
    "lbf ft": ("N m", 1.3558179483314004, 0.0),
    # other
    "%": ("-", 0.01, 0.0),
    "s": ("s", 1.0, 0.0),
    "ms": ("s", 1e-3, 0.0),
    "m": ("m", 1.0, 0.0),
    "mm": ("m", 1e-3, 0.0),
    "cm": ("m", 1e-2, 0.0),
    "degC": ("K", 1.0, 273.15),
    # mass
    "kg": ("kg", 1.0, 0.0),
    "t": ("kg", 1000.0, 0.0),
}


def unit_conversion(unit: str, target_unit: str | None = None) -> tuple[float, float]:
    """Return ``(factor, offset)`` converting ``unit`` to its SI unit (``si = v*factor + offset``).

    When ``target_unit`` is given, the SI unit of ``unit`` must match it, else ``ValueError``
    (e.g. mapping a ``deg`` signal onto a ``m/s`` channel).
    """
    key = unit.strip()
    if key not in UNITS:
        close = difflib.get_close_matches(key, list(UNITS), n=3)
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        known = ", ".join(k for k in UNITS if k)
        raise ValueError(f"unknown unit '{unit}'{hint} (known: {known})")
    si, factor, offset = UNITS[key]
    if target_unit is not None and si != target_unit and not (
        si in ("-", "0/1") and target_unit in ("-", "0/1")
    ):
        raise ValueError(f"unit '{unit}' converts to {si}, but the channel is in {target_unit}")
    return factor, offset
