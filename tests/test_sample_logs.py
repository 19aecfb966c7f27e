"""The bundled sample logs: reproducible from their documented command, readable with the default config."""

from __future__ import annotations

import hashlib

import pytest

from vehest_cli.cli import main
from vehest_cli.io.tripfile import read_trip

from .conftest import DEFAULT_CONFIG, REPO

SAMPLES = REPO / "sample_logs"


@pytest.mark.parametrize("name,args", [
    ("demo_drive.blf", ["--seconds", "60", "--seed", "1"]),
    ("demo_drive.mcap", ["--seconds", "30", "--seed", "2"]),
    ("damaged/demo_drive_truncated.blf", ["--seconds", "60", "--seed", "1", "--truncate", "0.6"]),
])
def test_sample_is_reproducible(tmp_path, name, args):
    from vehest_cli.sim.demo_bus import main as generate

    out = tmp_path / name.split("/")[-1]
    generate([str(out), *args])
    assert hashlib.sha256(out.read_bytes()).hexdigest() == hashlib.sha256((SAMPLES / name).read_bytes()).hexdigest()


@pytest.mark.parametrize("path", sorted(p for p in SAMPLES.rglob("*") if p.suffix in (".blf", ".asc", ".mcap")),
                         ids=lambda p: p.name)
def test_every_sample_ingests_with_the_default_config(tmp_path, capsys, path):
    out = tmp_path / "trip.parquet"
    with pytest.raises(SystemExit) as exc:
        main(["ingest", str(path), "-c", str(DEFAULT_CONFIG), "-o", str(out)])
    assert exc.value.code == 0
    trip = read_trip(out)
    assert len(trip.channels) >= 20
    assert trip.meta["reader"]["truncated"] == ("damaged" in path.parts)
