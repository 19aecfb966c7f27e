"""The bundled sample logs: reproducible from their documented command, readable with the default config."""

from __future__ import annotations

import hashlib

import pytest

from vehest_cli.cli import main
from vehest_cli.io.tripfile import read_trip

from .conftest import DEFAULT_CONFIG, REPO

SAMPLES = REPO / "sample_logs"
SCENARIOS = REPO / "configs" / "scenarios"


def _sha(p):
    return hashlib.sha256(p.read_bytes()).hexdigest()


@pytest.mark.parametrize("name,args", [
    ("demo_drive.blf", ["--seconds", "60", "--seed", "1"]),
    ("demo_drive.mcap", ["--seconds", "30", "--seed", "2"]),
    ("damaged/demo_drive_truncated.blf", ["--seconds", "60", "--seed", "1", "--truncate", "0.6"]),
])
def test_demo_sample_is_reproducible(tmp_path, name, args):
    from vehest_cli.sim.demo_bus import main as generate

    out = tmp_path / name.split("/")[-1]
    generate([str(out), *args])
    assert _sha(out) == _sha(SAMPLES / name)


@pytest.mark.parametrize("scenario,folder", [("mixed_ride", "ride"), ("commute", "commute"),
                                             ("terrain_set", "terrain")])
def test_simulated_sample_is_reproducible(tmp_path, capsys, scenario, folder):
    with pytest.raises(SystemExit) as exc:
        main(["simulate", str(SCENARIOS / f"{scenario}.yaml"), "-o", str(tmp_path)])
    assert exc.value.code == 0
    made = sorted(p.name for p in tmp_path.iterdir())
    assert made == sorted(p.name for p in (SAMPLES / folder).iterdir())
    for name in made:
        assert _sha(tmp_path / name) == _sha(SAMPLES / folder / name), name


@pytest.mark.parametrize("path", sorted(p for p in SAMPLES.rglob("*") if p.suffix in (".blf", ".asc", ".mcap")),
                         ids=lambda p: p.name)
def test_every_sample_ingests_with_the_default_config(tmp_path, capsys, path):
    out = tmp_path / "trip.parquet"
    with pytest.raises(SystemExit) as exc:
        main(["ingest", str(path), "-c", str(DEFAULT_CONFIG), "-o", str(out)])
    assert exc.value.code == 0
    trip = read_trip(out)
    assert "speed" in trip.channels and len(trip.channels) >= 10
    assert trip.meta["reader"]["truncated"] == ("damaged" in path.parts)


def test_labels_file_covers_the_terrain_set():
    import csv

    rows = list(csv.DictReader(open(SAMPLES / "terrain" / "labels.csv")))
    assert {r["file"] for r in rows} == {p.name for p in (SAMPLES / "terrain").glob("*.blf")}
    assert {r["label"] for r in rows} >= {"smooth_asphalt", "rough_asphalt", "gravel", "brick", "dirt_road"}
    for r in rows:
        assert float(r["t_end"]) > float(r["t_start"]) >= 0
