"""Config values with no upper bound, and hostile YAML (issue 13): each a clean exit-2 message,
never a crash, a hang or gigabytes."""

from __future__ import annotations

import os

import numpy as np
import pytest

from vehest_cli.config import config_from_dict, load_config
from vehest_cli.errors import ConfigError

from .conftest import DEFAULT_CONFIG, REPO


def test_max_gap_and_buses_are_bounded():
    with pytest.raises(ConfigError, match="resample.max_gap_s"):
        config_from_dict({"resample": {"max_gap_s": 1e300}})
    with pytest.raises(ConfigError, match="sources.buses"):
        config_from_dict({"sources": {"buses": []}})


def test_a_low_pass_above_nyquist_is_a_config_error():
    from vehest_cli.dsp.filters import lowpass

    with pytest.raises(ConfigError, match="Nyquist"):
        lowpass(np.zeros(100), 100.0, 60.0)


def test_a_prefilter_above_the_trips_nyquist_is_exit_2(tmp_path, capsys):
    import yaml

    from vehest_cli.cli import main

    cfg = yaml.safe_load(DEFAULT_CONFIG.read_text())
    cfg["sources"]["dbc"] = [str(REPO / "configs" / "vehest_demo.dbc")]
    cfg["pipeline"] = [{"prefilter": {"cutoff_hz": 80, "rate_hz": 100}}, {"pc_ml": {"p": 3}}]
    p = tmp_path / "c.yaml"
    p.write_text(yaml.safe_dump(cfg))
    with pytest.raises(SystemExit) as exc:
        main(["estimate", str(REPO / "sample_logs" / "demo_drive.blf"), "-c", str(p), "-o", str(tmp_path / "o")])
    assert exc.value.code == 2 and "Nyquist" in capsys.readouterr().err


def _write(tmp_path, text):
    p = tmp_path / "c.yaml"
    p.write_text(text)
    return p


def test_a_billion_laughs_yaml_is_refused_quickly(tmp_path):
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    for i in range(1, 10):
        lines.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]")
    text = "vehicle:\n  " + "\n  ".join(lines) + "\n"
    with pytest.raises(ConfigError, match="aliases expand"):
        load_config(_write(tmp_path, text))


def test_deep_nesting_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="nested"):
        load_config(_write(tmp_path, "vehicle: " + "[" * 5000 + "]" * 5000 + "\n"))


def test_a_few_anchors_still_work(tmp_path):
    text = ("channels:\n  speed: &s {signal: VEHICLE_CCVS.VehSpeed, required: false}\n"
            "  accel_x: {signal: IMU_DATA.AccX, required: false}\n")
    assert "speed" in load_config(_write(tmp_path, text)).channels


@pytest.mark.skipif(not os.path.exists("/dev/zero"), reason="no /dev/zero")
def test_a_config_that_is_not_a_regular_file_is_refused(tmp_path):
    link = tmp_path / "zero.yaml"
    link.symlink_to("/dev/zero")
    with pytest.raises(ConfigError, match="not a regular file"):
        load_config(link)


def test_an_oversized_config_is_refused(tmp_path):
    p = tmp_path / "big.yaml"
    with open(p, "w") as f:
        f.write("# " + "x" * (17 << 20) + "\n")
    with pytest.raises(ConfigError, match="larger than"):
        load_config(p)
