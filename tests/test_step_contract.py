"""The step contract (``steps/base.py``), for every step in the ``STEPS`` registry: options
validated by the step's own model (unknown keys named with the closest valid one), a run on a
minimal trip that returns a well-formed ``StepResult``, ``optional`` honoured; and the
pipeline around them: YAML order, a toy estimator added with one class and one registry line,
the typed vehicle section."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vehest_cli.config import config_from_dict, load_config
from vehest_cli.errors import ConfigError, VehestError
from vehest_cli.estimators.base import EstimateResult, TraceRecorder
from vehest_cli.flags import Flag
from vehest_cli.io.ingest import ingest_log, read_channels
from vehest_cli.io.tripfile import TripTable
from vehest_cli.pipeline import PlannedStep, parse_pipeline, run_config, run_pipeline
from vehest_cli.steps import STEPS, register
from vehest_cli.steps.base import Estimate, Step, StepContext, StepOptions, StepResult

from .conftest import DEFAULT_CONFIG, REPO

# options a step needs that have no default (everything else is defaulted)
REQUIRED = {"terrain": {"model": str(REPO / "configs" / "terrain-model")}}


def _options(name, **extra):
    return STEPS[name].Options.model_validate({**REQUIRED.get(name, {}), **extra})


@pytest.fixture(scope="module")
def demo_trip():
    """The 60 s demo drive: every canonical channel the steps use."""
    cfg = load_config(DEFAULT_CONFIG)
    log = REPO / "sample_logs" / "demo_drive.blf"
    return ingest_log(log, cfg), cfg, log


def _context(cfg, log=None):
    reader = (lambda ch, rate: read_channels(log, cfg, ch, rate)) if log is not None else None
    return StepContext(vehicle=cfg.vehicle, base_dir=cfg.base_dir, reader=reader)


@pytest.mark.parametrize("name", list(STEPS))
def test_every_step_validates_its_options_and_names_the_closest_key(name):
    opts = _options(name)
    assert isinstance(opts, StepOptions) and opts.optional is False
    field = next(f for f in type(opts).model_fields if f != "optional")
    with pytest.raises(ConfigError) as exc:
        parse_pipeline(config_from_dict({"pipeline": [{name: {**REQUIRED.get(name, {}), field + "x": 1}}]}))
    assert f"pipeline[0].{name}.{field}x" in str(exc.value) and f"did you mean {field}?" in str(exc.value)


@pytest.mark.parametrize("name", list(STEPS))
def test_every_step_runs_on_a_minimal_trip_and_returns_a_well_formed_result(name, demo_trip):
    trip, cfg, log = demo_trip
    ctx = _context(cfg, log)
    res = STEPS[name].run(trip, _options(name), ctx)
    assert isinstance(res, StepResult)
    assert isinstance(res.warnings, list) and all(isinstance(w, str) for w in res.warnings)
    assert all(isinstance(f, Flag) for f in res.flags)
    for key, est in res.estimates.items():
        assert isinstance(est, Estimate) and isinstance(est.result, EstimateResult)
        assert est.group in ("suspension", "powertrain") and isinstance(est.rank, int)
        r = est.result
        assert r.trace_t.shape == r.trace_value.shape == r.trace_std.shape
        assert all(isinstance(f, Flag) for f in r.flags)
        json.dumps(r.summary())  # JSON-ready
    if name == "fusion":
        assert res.mass is not None and res.mass["flags"] == [Flag.NO_ESTIMATE.value]  # nothing before it
    if name == "terrain":
        assert res.terrain is not None and res.terrain.rows


@pytest.mark.parametrize("name", [n for n in STEPS if STEPS[n].needs(_options(n))])
def test_every_step_honours_optional_on_a_trip_without_its_channels(name, demo_trip):
    trip, cfg, _ = demo_trip
    step = STEPS[name]
    bare = TripTable({"t": trip.columns["t"]}, {"rate_hz": 100.0})
    ctx = _context(cfg)  # no log behind the trip: a step that reads again cannot
    skipped = run_pipeline(bare, [PlannedStep(step, _options(name, optional=True), "test")], ctx)
    assert skipped.skipped == [step.label(_options(name))]
    assert any(w.startswith(f"{step.label(_options(name))} skipped (optional): ") for w in skipped.warnings)
    with pytest.raises(VehestError) as exc:
        run_pipeline(bare, [PlannedStep(step, _options(name), "test")], _context(cfg))
    assert exc.value.exit_code == 2


def test_a_pipeline_runs_in_the_order_written(demo_trip):
    trip, cfg, _ = demo_trip
    base = {"vehicle": {"preset": "altima"}}
    order = [{"longitudinal": {}}, {"rls": {}}, {"prefilter": {"cutoff_hz": 3.0}}, {"pc_ml": {"p": 3}},
             {"fusion": {}}, {"ekf": {}}]
    res = run_config(trip, config_from_dict({**base, "pipeline": order}))
    assert res.ran == ["longitudinal", "rls", "prefilter", "pc_ml", "fusion", "ekf"]
    assert list(res.estimates) == ["longitudinal", "rls", "pc_ml", "ekf"]
    # the prefilter applies to the steps after it only: rls as with the default prefilter,
    # pc_ml as with the 3 Hz one, each compared with a pipeline of that step alone
    alone_rls = run_config(trip, config_from_dict({**base, "pipeline": [{"rls": {}}]})).results["rls"]
    alone_pc = run_config(trip, config_from_dict({**base, "pipeline": [{"prefilter": {"cutoff_hz": 3.0}},
                                                                       {"pc_ml": {"p": 3}}]})).results["pc_ml"]
    default_pc = run_config(trip, config_from_dict({**base, "pipeline": [{"pc_ml": {"p": 3}}]})).results["pc_ml"]
    assert res.results["rls"].value == alone_rls.value
    assert res.results["pc_ml"].value == alone_pc.value != default_pc.value
    # fusion placed before ekf fuses what ran before it
    assert all(m["estimator"] != "ekf" for m in res.mass["methods"])


class ToyStep(Step):
    """A toy estimator: the sprung mass as K / omega^2 with omega the body's zero-crossing rate
    (nonsense physics, a real contract): one class and one registry line."""

    name = "toy"

    class Options(StepOptions):
        report_s: float = 5.0

    def needs(self, options):
        return ("accel_z_body",)

    def run(self, trip, options, context):
        from vehest_cli.errors import MissingChannelError
        from vehest_cli.steps.base import StepUnavailable

        if "accel_z_body" not in trip.columns:
            raise StepUnavailable(MissingChannelError("toy needs accel_z_body"))
        y = np.nan_to_num(trip.columns["accel_z_body"] - np.nanmean(trip.columns["accel_z_body"]))
        rec = TraceRecorder(trip.rate_hz, options.report_s)
        for k in rec.ends(y.size):
            crossings = np.count_nonzero(np.diff(np.sign(y[: k + 1])) != 0)
            omega = np.pi * crossings / ((k + 1) / trip.rate_hz)
            rec.add(trip.columns["t"][k], context.vehicle.ride_geometry().K / omega ** 2, 50.0)
        t, m, sd, _ = rec.arrays()
        res = EstimateResult(name="toy", quantity="sprung_mass", trace_t=t, trace_value=m, trace_std=sd,
                             value=float(m[-1]), std=50.0, converged=True)
        return StepResult(estimates={"toy": Estimate(res, "suspension", rank=100)})


def test_a_toy_estimator_takes_one_class_and_one_registry_entry(tmp_path, monkeypatch):
    import jsonschema

    from vehest_cli.jobs.estimate import estimate_trip

    monkeypatch.setitem(STEPS, "toy", STEPS.get("toy"))  # removed again after the test
    del STEPS["toy"]
    register(ToyStep())
    with pytest.raises(ValueError):
        register(ToyStep())  # one name, one step
    cfg = load_config(DEFAULT_CONFIG).with_overrides({"pipeline": [{"toy": {"report_s": 10}}]})
    summ, _ = estimate_trip(REPO / "sample_logs" / "demo_drive.blf", cfg, [], tmp_path)
    assert list(summ["estimates"]) == ["toy"] and summ["estimates"]["toy"]["value_kg"] > 0
    assert summ["mass"]["methods"][0]["estimator"] == "toy"  # the fusion found it by its group
    schema = json.loads((REPO / "vehest_cli" / "report" / "summary.schema.json").read_text())
    jsonschema.validate(summ, schema)


def test_an_unknown_vehicle_key_is_an_exit_2_error_naming_it_and_the_closest(tmp_path, capsys):
    from vehest_cli.cli import main

    cfg = tmp_path / "c.yaml"
    cfg.write_text("vehicle: {preset: altima, wheel_radious_m: 0.3}\n")
    with pytest.raises(SystemExit) as exc:
        main(["estimate", str(REPO / "sample_logs" / "demo_drive.blf"), "-c", str(cfg), "-o", str(tmp_path / "o")])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "wheel_radious_m" in err and "did you mean wheel_radius_m?" in err
    with pytest.raises(ConfigError, match="did you mean mass_mean_kg"):
        config_from_dict({"vehicle": {"prior": {"mass_mean_kgg": 1, "mass_spread_kg": 1, "damping_mean_nspm": 2,
                                                "damping_spread_nspm": 1}}})
    with pytest.raises(ConfigError, match="did you mean altima"):
        config_from_dict({"vehicle": {"preset": "altma"}})


def test_presets_resolve_at_load_and_values_override_them():
    v = config_from_dict({"vehicle": {"preset": "altima", "spring_front_npm": 50_000.0}}).vehicle
    assert v.spring_front_npm == 50_000.0 and v.wheelbase_m == 2.59  # override, and the preset's value
    assert v.ride_prior().mass_mean == 1400.0 and v.ride_prior().damping_mean == 8000.0
    bare = config_from_dict({}).vehicle
    with pytest.raises(ConfigError, match="spring_front_npm"):
        bare.ride_geometry()


@pytest.mark.parametrize("rate", ["0", "nan", "inf", "1e9", "-5"])
def test_rate_on_the_command_line_is_validated_like_the_config(rate, tmp_path, capsys):
    from vehest_cli.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["ingest", str(REPO / "sample_logs" / "demo_drive.blf"), "-c", str(DEFAULT_CONFIG), "--rate", rate,
              "-o", str(tmp_path / "t.parquet")])
    assert exc.value.code == 2
    assert "--rate: resample.rate_hz" in capsys.readouterr().err
    assert not (tmp_path / "t.parquet").exists()


def test_the_default_pipeline_is_built_from_the_registry_and_the_channels(demo_trip):
    trip, _, _ = demo_trip
    planned = parse_pipeline(config_from_dict({}), trip.channels)
    names = [p.label for p in planned]
    assert names == ["prefilter", "pc_ml", "pc_ml (order 4)", "exact_ml", "rls", "rtls", "ekf", "ukf",
                     "longitudinal", "fusion"]
    speed_only = parse_pipeline(config_from_dict({}), ["speed"])
    assert [p.label for p in speed_only] == ["prefilter", "fusion"]
