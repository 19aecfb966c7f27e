"""``noconfig.py``: the pydantic-free defaults ``vehest info`` reads a log with when no config
file exists are ``Config()``'s own, field by field, and ``info`` gives the same answer with them
as with an empty config file validated by pydantic, without importing pydantic."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys

from vehest_cli.config import Config
from vehest_cli.noconfig import NoConfig

from .conftest import REPO


def test_the_defaults_are_configs_own_field_by_field():
    real, light = Config(), NoConfig()
    for section in ("sources", "resample"):
        want = getattr(real, section).model_dump()
        got = dataclasses.asdict(getattr(light, section))
        assert set(got) == set(want), section  # a field added to Config must be added here
        for k, v in want.items():
            assert (list(got[k]) if isinstance(got[k], tuple) else got[k]) == v, f"{section}.{k}"
    assert dict(light.channels) == real.channels and light.path is None and light.pipeline == real.pipeline
    assert light.full().model_dump() == real.model_dump()
    assert light.with_overrides({"sources": {"j1939": True}}).sources.j1939 is True
    from vehest_cli.config import config_from_dict

    assert config_from_dict(light.model_dump()).model_dump() == real.model_dump()  # a table's record of it


def _info(args, cwd):
    code = ("import sys; sys.argv = ['vehest'] + sys.argv[1:]; "
            "from vehest_cli.cli import main\n"
            "try:\n    main(sys.argv[1:])\nexcept SystemExit as e:\n    code = e.code\n"
            "print('PYDANTIC' if 'pydantic' in sys.modules else 'NONE', file=sys.stderr)\nsys.exit(code)")
    env = {k: v for k, v in os.environ.items() if k != "VEHEST_CONFIG"}
    r = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, cwd=cwd, env=env,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout), r.stderr.strip().splitlines()[-1]


def test_info_without_a_config_matches_an_empty_validated_config_and_skips_pydantic(tmp_path):
    log = tmp_path / "drive.blf"
    log.write_bytes((REPO / "sample_logs" / "demo_drive.blf").read_bytes())
    dbc = str(REPO / "configs" / "vehest_demo.dbc")
    light, imported = _info(["info", str(log), "--dbc", dbc, "--json"], tmp_path)
    assert imported == "NONE"
    (tmp_path / "empty.yaml").write_text("{}\n")
    full, imported = _info(["info", str(log), "--dbc", dbc, "--json", "-c", str(tmp_path / "empty.yaml")], tmp_path)
    assert imported == "PYDANTIC"
    assert light == full and light["dbc"]["decoded_frames"] > 0


def test_ingest_without_a_config_writes_the_table_an_empty_validated_config_writes(tmp_path):
    import pyarrow.parquet as pq

    log = tmp_path / "drive.blf"
    log.write_bytes((REPO / "sample_logs" / "demo_drive.blf").read_bytes())
    dbc = str(REPO / "configs" / "vehest_demo.dbc")
    (tmp_path / "empty.yaml").write_text("{}\n")
    tables = {}
    for name, extra in (("light", []), ("full", ["-c", str(tmp_path / "empty.yaml")])):
        r = subprocess.run([sys.executable, "-m", "vehest_cli.cli", "-q", "ingest", str(log), "--dbc", dbc,
                            "-o", str(tmp_path / f"{name}.parquet"), *extra], capture_output=True, text=True,
                           cwd=tmp_path, timeout=120)
        assert r.returncode == 0, r.stderr
        tables[name] = pq.read_table(tmp_path / f"{name}.parquet")
    assert tables["light"].equals(tables["full"])  # the same columns, values and order
    meta = {k: json.loads(v) for k, v in tables["light"].schema.metadata.items() if k == b"vehest"}
    assert meta, tables["light"].schema.metadata.keys()
