"""``vehest init-config`` (issue 15): from an unknown log to a first estimate in two commands.
On the demo bus its suggestions equal the hand-written ``configs/default.yaml`` (the
reference); on a ROS 2 recording it maps the standard message types; what it writes loads
and runs."""

from __future__ import annotations

import pytest
import yaml

from .conftest import DEFAULT_CONFIG, REPO


def _init(capsys, *args):
    from vehest_cli.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["-q", "init-config", *map(str, args)])
    assert exc.value.code == 0
    return capsys.readouterr().out


def test_on_the_demo_bus_it_suggests_what_the_hand_written_config_maps(tmp_path, capsys):
    text = _init(capsys, REPO / "sample_logs" / "demo_drive.blf", "--dbc", REPO / "configs" / "vehest_demo.dbc")
    got = yaml.safe_load(text)["channels"]
    want = yaml.safe_load(DEFAULT_CONFIG.read_text())["channels"]
    both = set(got) & set(want)
    assert len(both) >= 18
    assert {c: got[c]["signal"] for c in both} == {c: want[c]["signal"] for c in both}
    (tmp_path / "vehest.yaml").write_text(text)
    from vehest_cli.cli import main

    with pytest.raises(SystemExit) as exc:  # the second command: a first estimate
        main(["-q", "estimate", str(REPO / "sample_logs" / "demo_drive.blf"), "-c", str(tmp_path / "vehest.yaml"),
              "-o", str(tmp_path / "o"), "--json"])
    assert exc.value.code == 0


def test_a_ros2_recording_gets_its_imu_mapped(tmp_path, capsys):
    from vehest_cli.sim.demo_bus import demo_frames
    from vehest_cli.sim.writers import write_mcap_ros2

    p = tmp_path / "ros.mcap"
    write_mcap_ros2(demo_frames(duration_s=5.0, seed=1), p)
    got = yaml.safe_load(_init(capsys, p))["channels"]
    imu = {c: m for c, m in got.items() if m.get("field", "").startswith(("linear_acceleration", "angular_velocity"))}
    assert imu["accel_x"]["field"] == "linear_acceleration.x" and imu["yaw_rate"]["field"] == "angular_velocity.z"
    assert len(imu) == 6
