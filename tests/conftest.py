"""Shared fixtures: third-party files from ../shared/realdata and demo logs made once per run."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pytest

# the DBC plan cache (io/dbc_cache.py) of this test run, not the user's ~/.cache/vehest;
# subprocesses the tests start inherit it
os.environ.setdefault("VEHEST_CACHE_DIR", tempfile.mkdtemp(prefix="vehest-test-cache-"))

REPO = Path(__file__).resolve().parents[1]
REALDATA = Path(os.environ.get("VEHEST_REALDATA", REPO.parent / "shared" / "realdata"))
DEMO_DBC = REPO / "configs" / "vehest_demo.dbc"
DEFAULT_CONFIG = REPO / "configs" / "default.yaml"


def realdata(*parts: str) -> Path:
    p = REALDATA.joinpath(*parts)
    if not p.exists():
        pytest.skip(f"third-party test files not found at {p} (set VEHEST_REALDATA to ../shared/realdata)")
    return p


def run_cli(capsys, *args, quiet: bool = True) -> tuple[int, str, str]:
    """``vehest -q ARGS`` (``quiet=False``: ``vehest ARGS``) in this process: (exit code, stdout, stderr)."""
    from vehest_cli.cli import main

    capsys.readouterr()
    try:
        main([*(["-q"] if quiet else []), *map(str, args)])
        code = 0
    except SystemExit as exc:
        code = exc.code or 0
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture(scope="session")
def demo_frames():
    from vehest_cli.sim.demo_bus import demo_frames as make

    return make(duration_s=20.0, seed=5)


@pytest.fixture(scope="session")
def demo_logs(tmp_path_factory, demo_frames):
    """The same 20 s demo drive as BLF, ASC, MCAP and candump (keyed by reader format), and as
    PCAN TRC without its CAN FD frames (python-can's TRC writer does not write FD)."""
    from vehest_cli.sim.demo_bus import WRITERS
    from vehest_cli.sim.writers import write_trc

    d = tmp_path_factory.mktemp("demo")
    out = {}
    for suffix, write in WRITERS.items():
        p = d / f"drive{suffix}"
        write(demo_frames, p)
        out[{".log": "candump"}.get(suffix, suffix.lstrip("."))] = p
    write_trc(demo_frames, d / "drive.trc")
    out["trc"] = d / "drive.trc"
    real_mf4 = REALDATA / "css-electronics" / "LOG" / "2F6913DB" / "00000004" / "00000001.MF4"
    if real_mf4.is_file():  # no MF4 writer here: a real CANedge log (readers' contract tests)
        out["mf4"] = real_mf4
    return out
