"""Which logs a batch covers: files, folders (recursive), globs and fsspec URLs, each with its
vehicle id and trip name.

The vehicle id comes from ``--vehicle-pattern``, a regular expression with a named group
``vehicle`` searched in the log's path (default: the log's parent folder name); the trip name
is the log's file name without its suffix (with it, as ``drive_mcap``, when one vehicle has
logs of the same name in two formats).  Outputs go to ``OUT/<vehicle>/<trip>/``.  Files that
are not of a log format vehest reads are listed (``Discovery.unsupported``), never dropped
silently; hidden files (``.name``) are not looked at.
"""

from __future__ import annotations

import glob
import re
from dataclasses import dataclass
from pathlib import Path

from ..errors import ConfigError
from ..io.formats import SUFFIXES


@dataclass(frozen=True)
class TripJob:
    source: str  # as the user named it (a path or a URL)
    vehicle: str
    trip: str

    @property
    def is_url(self) -> bool:
        return "://" in self.source and not self.source.startswith("file://")


def _is_log(name: str) -> bool:
    return any(name.lower().endswith(s) for s in SUFFIXES)


def _trip_name(name: str) -> str:
    for s in sorted(SUFFIXES, key=len, reverse=True):
        if name.lower().endswith(s):
            return name[: -len(s)]
    return name


def _urls(pattern: str) -> list[str]:
    import fsspec

    try:
        fs, _, paths = fsspec.get_fs_token_paths(pattern)
    except (ImportError, ValueError) as exc:
        raise ConfigError(f"{pattern}: cannot open this URL ({exc}); for s3:// install s3fs") from None
    proto = pattern.split("://", 1)[0]
    out = []
    for p in paths:
        if fs.isdir(p):
            out += [f for f in fs.find(p) if _is_log(f)]
        elif _is_log(p):
            out.append(p)
    return [f"{proto}://{p}" if "://" not in p else p for p in out]


@dataclass
class Discovery:
    """What the inputs hold: the logs to run, inputs naming nothing readable (with why), and
    the files found but not of a log format vehest reads (never dropped silently)."""

    jobs: list[TripJob]
    bad: list[tuple[str, str]]
    unsupported: list[str]

    def __iter__(self):  # ``jobs, bad = discover(...)`` as before
        return iter((self.jobs, self.bad))

    def unsupported_by_type(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for f in self.unsupported:
            suffix = Path(f).suffix.lower() or "(no suffix)"
            out[suffix] = out.get(suffix, 0) + 1
        return dict(sorted(out.items(), key=lambda kv: (-kv[1], kv[0])))


def discover(inputs: list[str], vehicle_pattern: str | None = None) -> Discovery:
    """The logs in ``inputs`` (files, folders, globs, ``file://`` paths and globs, fsspec URLs)."""
    rx = re.compile(vehicle_pattern) if vehicle_pattern else None
    if rx is not None and "vehicle" not in rx.groupindex:
        raise ConfigError("--vehicle-pattern needs a named group, e.g. '(?P<vehicle>VAN[0-9]+)'")
    found: list[str] = []
    bad: list[tuple[str, str]] = []
    unsupported: list[str] = []
    for item in inputs:
        if "://" in item and not item.startswith("file://"):
            urls = _urls(item)
            found += urls
            if not urls:
                bad.append((item, "no log files at this URL"))
            continue
        local = item.removeprefix("file://")
        p = Path(local)
        if any(c in local for c in "*?["):
            hits = sorted(glob.glob(local, recursive=True))
            files = [h for h in hits if Path(h).is_file()]
            found += [h for h in files if _is_log(h)]
            unsupported += [h for h in files if not _is_log(h)]
            if not hits:
                bad.append((item, "the pattern matches nothing"))
        elif p.is_dir():
            files = sorted(str(f) for f in p.rglob("*") if f.is_file() and not f.name.startswith("."))
            found += [f for f in files if _is_log(f)]
            unsupported += [f for f in files if not _is_log(f)]
        elif p.is_file():
            found.append(str(p))
        else:
            bad.append((item, "no such file or folder"))
    jobs, seen = [], set()
    for src in found:
        if src in seen:
            continue
        seen.add(src)
        name = src.rstrip("/").split("/")[-1]
        vehicle = None
        if rx is not None:
            m = rx.search(src)
            vehicle = m.group("vehicle") if m else None
        if vehicle is None:
            parent = src.rstrip("/").split("/")[-2:-1]
            vehicle = parent[0] if parent else "unknown"
        jobs.append(TripJob(src, _safe(vehicle), _safe(_trip_name(name))))
    return Discovery(_unique_trips(jobs), bad, unsupported)


def _unique_trips(jobs: list[TripJob]) -> list[TripJob]:
    """Logs of one vehicle with the same name but another format (``drive.blf``, ``drive.mcap``)
    get their suffix in the trip name (``drive_blf``, ``drive_mcap``), so each has a folder."""
    count: dict[tuple[str, str], int] = {}
    for j in jobs:
        count[(j.vehicle, j.trip)] = count.get((j.vehicle, j.trip), 0) + 1
    out = []
    for j in jobs:
        if count[(j.vehicle, j.trip)] > 1:
            name = j.source.rstrip("/").split("/")[-1]
            suffix = name[len(j.trip):].lstrip(".").replace(".", "_").lower()
            j = TripJob(j.source, j.vehicle, _safe(f"{j.trip}_{suffix}") if suffix else j.trip)
        out.append(j)
    return out


def _safe(name: str) -> str:
    """A name that is one path component."""
    out = re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._") or "unnamed"
    return out[:120]
