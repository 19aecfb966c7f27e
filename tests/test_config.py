"""Config loading: validation messages name the key path; units convert correctly."""

from __future__ import annotations

import math

import pytest

from vehest_cli.channels import G0, unit_conversion
from vehest_cli.config import load_config
from vehest_cli.errors import ConfigError

from .conftest import DEFAULT_CONFIG


def _write(tmp_path, text):
    p = tmp_path / "c.yaml"
    p.write_text(text)
    return p


def test_default_config_loads_and_resolves_dbc_relative_to_file():
    cfg = load_config(DEFAULT_CONFIG)
    assert cfg.sources.dbc[0].is_file()
    assert cfg.channels["speed"].signal == "VEHICLE_CCVS.VehSpeed"


@pytest.mark.parametrize("text,fragment", [
    ("resample:\n  rate_hz: 0\n", "resample.rate_hz"),
    ("resampel:\n  rate_hz: 100\n", "resampel"),
    ("channels:\n  speeed: {signal: A.B}\n", "did you mean speed"),
    ("channels:\n  speed: {signal: AB}\n", "MESSAGE.SIGNAL"),
    ("channels:\n  speed: {signal: A.B, unit: furlongs}\n", "unknown unit"),
    ("channels:\n  speed: {signal: A.B, unit: deg}\n", "converts to rad"),
    ("channels:\n  speed: {topic: /imu}\n", "field"),
    ("sources:\n  dbc: [missing.dbc]\n", "file not found"),
    ("sources:\n  mcap_time: header_stamp\n", "sources.mcap_time"),
    ("channels: [1, 2\n", "not valid YAML"),
])
def test_bad_configs_name_the_key(tmp_path, text, fragment):
    with pytest.raises(ConfigError) as exc:
        load_config(_write(tmp_path, text))
    assert fragment in str(exc.value)


def test_missing_config_file():
    with pytest.raises(ConfigError, match="not found"):
        load_config("/nonexistent/vehest.yaml")


@pytest.mark.parametrize("unit,value,si", [
    ("km/h", 36.0, 10.0), ("mph", 1.0, 0.44704), ("g", 1.0, G0), ("deg", 180.0, math.pi),
    ("deg/s", 90.0, math.pi / 2), ("rpm", 60.0, 2 * math.pi), ("%", 50.0, 0.5), ("degC", 0.0, 273.15),
])
def test_unit_conversions(unit, value, si):
    factor, offset = unit_conversion(unit)
    assert value * factor + offset == pytest.approx(si)


def test_a_misnamed_channel_is_pointed_at_the_channel_meant():
    from vehest_cli.channels import canonical, suggestions

    assert suggestions("vehicle_speed")[0] == "speed"  # not engine_speed, which is closer in spelling
    assert suggestions("wheel_speed")[0].startswith("wheel_speed_")
    assert suggestions("yaw")[0] == "yaw_rate"
    with pytest.raises(KeyError, match="did you mean speed"):
        canonical("vehicle_speed")


@pytest.mark.parametrize("name", ["altima", "bmw325", "light_truck"])
def test_each_presets_prior_holds_its_own_vehicle_with_room_to_spare(name):
    """A preset's sprung prior must hold the vehicle it names (the simulator's preset of the
    same name): its sprung mass up to 1.3x, and its four dampers' total +-20 % (the light
    truck's prior once stopped at 23,000 N s/m below its own 25,500, and the pitch models read
    it 3-10 % low with the damping held to the prior)."""
    import numpy as np

    from vehest_cli.sim.vehicle import preset
    from vehest_cli.vehicles import VehicleConfig

    v = preset(name)
    prior = VehicleConfig(preset=name).prior
    damping = 2 * np.mean([v.damper_front_comp, v.damper_front_reb]) + 2 * np.mean([v.damper_rear_comp,
                                                                                   v.damper_rear_reb])
    lo_m, hi_m = prior.mass_mean_kg - prior.mass_spread_kg, prior.mass_mean_kg + prior.mass_spread_kg
    lo_c = prior.damping_mean_nspm - prior.damping_spread_nspm
    hi_c = prior.damping_mean_nspm + prior.damping_spread_nspm
    assert lo_m < 0.85 * v.sprung_mass_kg and 1.3 * v.sprung_mass_kg < hi_m
    assert lo_c < 0.8 * damping and 1.2 * damping < hi_c


def test_a_vehicle_without_a_prior_gets_one_from_its_own_mass_and_springs():
    """No ``prior:`` and no preset: the sprung mass prior is the nominal sprung mass +-50 %, and
    the damping prior the damping of heave damping ratios 0.1-0.8 on the configured springs over
    that mass range (``C = 2 zeta sqrt(K m)``), so a light truck's 25,500 N s/m lies inside; the
    small car's default (500-11,500 N s/m) only when the config says nothing of the springs."""
    from vehest_cli.models.base_excitation import DEFAULT_PRIOR
    from vehest_cli.vehicles import VehicleConfig

    truck = VehicleConfig(spring_front_npm=75_000.0, spring_rear_npm=110_000.0, wheelbase_m=3.45, cg_to_front_m=1.6,
                          nominal_total_mass_kg=2630.0, unsprung_mass_kg=330.0).ride_prior()
    assert (truck.mass_mean, truck.mass_spread) == pytest.approx((2300.0, 1150.0))
    K = 2 * (75_000.0 + 110_000.0)
    lo, hi = truck.damping_mean - truck.damping_spread, truck.damping_mean + truck.damping_spread
    assert lo == pytest.approx(2 * 0.1 * (K * 1150.0) ** 0.5) and hi == pytest.approx(2 * 0.8 * (K * 3450.0) ** 0.5)
    assert lo < 25_500.0 < hi
    told = VehicleConfig(preset="light_truck", prior={"mass_mean_kg": 2000.0, "mass_spread_kg": 500.0,
                                                      "damping_mean_nspm": 9000.0, "damping_spread_nspm": 1000.0})
    assert told.ride_prior().damping_mean == 9000.0  # a prior given is the prior used
    assert VehicleConfig().ride_prior() == DEFAULT_PRIOR
