"""The calibrated stand (issue 14): the seed's gains in the seed's units, the shipped
calibration, and the calibrated stand built from it. No closed-loop run here: the fit itself
is `famsim calibrate`'s, and reproduce's report judges it."""

import math
import tomllib

import pytest

from famsim.calibrate import (
    ACTUATORS,
    DELAY_KEY,
    FITTED,
    PARAMETERS,
    actuator_of,
    calibrated_spec,
    calibrated_stand,
    calibration_path,
    factors,
    load_calibrations,
    pattern_search,
    starting_values,
)
from famsim.cli import main
from famsim.config import ConfigError
from famsim.experiments.report import worst_factor
from famsim.experiments.spec import builtin_path, load_experiment, parse_experiment

INCH, LBF = 0.0254, 4.4482216152605


def _law(spec, name):
    return next(law for law in spec.laws if law.name == name)


def test_the_seed_units_readings():
    lic = _law(load_experiment("ham-impedance"), "lic").seed_units_gains
    assert lic.kp == pytest.approx(20.0 / LBF)  # 20 V/lbf = 4.5 V/N
    assert lic.virtual_stiffness == pytest.approx(5 * LBF / INCH)  # 5 lbf/in = 875.6 N/m (seed: 0.876 N/mm)
    assert lic.virtual_damping == pytest.approx(0.01 * LBF / INCH)
    pid = _law(load_experiment("ham-position"), "pid").seed_units_gains
    assert pid.kp == pytest.approx(100.0 / INCH) and pid.ki == pytest.approx(2.0 / INCH)
    seed = _law(load_experiment("ham-position"), "pid").seed_gains
    assert pid.kp == pytest.approx(seed.kp, rel=1e-3)  # the printed 3.94 V/mm is 100 V/in, rounded
    smc = _law(load_experiment("pam-case-study-1"), "smc")
    assert smc.seed_units_gains.kp == pytest.approx(1000 * smc.seed_gains.kp)  # the mm bracket
    assert smc.seed_units_gains.eta == pytest.approx(smc.seed_gains.eta)  # 1 in/s^3 = 25.4 mm/s^3
    ham = _law(load_experiment("ham-position"), "smc")
    assert ham.seed_units_gains.kp == pytest.approx(1000 * ham.seed_gains.kp)


def test_the_shipped_calibration_is_complete_and_within_bounds():
    calibrations = load_calibrations()
    assert set(calibrations) == set(ACTUATORS)
    for actuator, calibration in calibrations.items():
        assert calibration.fitted_on == ACTUATORS[actuator]
        assert calibration.command.startswith(f"famsim calibrate {ACTUATORS[actuator]}")
        assert tuple(calibration.values) == FITTED[actuator] + (DELAY_KEY,)
        assert calibration.values[DELAY_KEY] == 1  # the files' one sample (docs/calibration.md 4.5)
        for key, value in calibration.values.items():
            if key != DELAY_KEY:
                assert PARAMETERS[key].low <= value <= PARAMETERS[key].high
    # its TOML round-trips
    text = "\n".join(c.to_toml() for c in calibrations.values())
    assert set(tomllib.loads(text)) == set(ACTUATORS)
    assert calibration_path().is_file()


def test_the_calibrated_stand_is_the_realistic_one_with_the_fit():
    spec = load_experiment("ham-position")
    values = {"valve_capacity": 2.0, "valve_bandwidth": 40.0, "valve_dead_band": 0.5}
    stand = calibrated_stand(spec, values)
    assert stand.plant.valve.max_area == pytest.approx(2.0 * spec.plant.valve.max_area)
    assert stand.plant.valve.bandwidth == 40.0 and stand.valve_bandwidth == 40.0
    assert stand.sensors.valve_dead_band == 0.5
    assert stand.sensors.valve_hysteresis > 0.0 and stand.sensors.timing_jitter > 0.0
    assert stand.plant.valve.flow_asymmetry == 0.1
    assert stand.plant.valve.critical_pressure_ratio == 0.0  # a servo valve: no ISO 6358 b
    assert stand.stand.plant is stand.plant  # one plant for the runner and the stand's record
    # the ideal file is untouched
    assert spec.plant.valve.flow_asymmetry == 0.0 and spec.sensors.valve_hysteresis == 0.0
    assert calibrated_spec(spec) is not None


def test_the_fitted_parameters_reach_the_stand():
    spec = load_experiment("ham-position")
    values = {"flow_asymmetry": -0.2, "valve_laminar_drop": 2e5}
    stand = calibrated_stand(spec, values)
    assert stand.plant.valve.flow_asymmetry == -0.2 and stand.plant.valve.laminar_pressure_drop == 2e5
    assert starting_values(spec, FITTED["ham"]) == {
        "valve_capacity": 1.0,
        "valve_bandwidth": 100.0,  # the file's
        "valve_dead_band": 0.2,  # the realistic stand's
        "flow_asymmetry": 0.1,
        "valve_laminar_drop": 1e6,  # the preset's
        "guide_friction": 0.0,  # the ideal and the realistic stand have none
    }
    pam = calibrated_stand(load_experiment("pam-case-study-1"), {})
    assert pam.plant.valve.critical_pressure_ratio == 0.3  # the realistic orifice valve's own b
    assert pam.plant.load.guide_friction == 0.0  # not fitted: none


def test_a_fitted_guide_friction_and_hysteresis_reach_the_stand():
    spec = load_experiment("ham-position")  # a 2 kg moving mass, a 0.1 ms integrator step
    stand = calibrated_stand(spec, {"guide_friction": 4.0, "valve_hysteresis": 0.25})
    load = stand.plant.load
    assert load.guide_friction == 4.0 and load.guide_breakaway == pytest.approx(5.2)  # 1.3 F_c
    assert load.stribeck_velocity == 2e-3
    # v_e = F_s dt / M = 5.2 N x 1e-4 s / 2 kg: the friction's slope at rest, times the step, is 1
    assert load.stick_velocity == pytest.approx(5.2 * 1e-4 / 2.0)
    assert stand.sensors.valve_hysteresis == 0.25
    assert spec.plant.load.guide_friction == 0.0  # the ideal file is untouched


def test_the_compass_search_finds_a_known_minimum_within_its_bounds():
    target = {"valve_capacity": 2.25, "valve_dead_band": 0.35}
    seen = []

    def cost(values):
        seen.append(values)
        return (
            math.log(values["valve_capacity"] / target["valve_capacity"]) ** 2
            + (values["valve_dead_band"] - target["valve_dead_band"]) ** 2
            + (values["flow_asymmetry"] - 0.5) ** 2  # outside the bounds: the search stops at 0.4
        )

    start = {"valve_capacity": 1.0, "valve_dead_band": 0.2, "flow_asymmetry": 0.1}
    best, best_cost, evaluations = pattern_search(cost, start, max_evaluations=60)
    assert evaluations == len(seen) <= 60
    assert best["valve_capacity"] == pytest.approx(2.25)  # 1.5^2, on the search's lattice
    assert best["valve_dead_band"] == pytest.approx(0.35)  # 0.2 + 0.1 + 0.05 after one halving
    assert best["flow_asymmetry"] == 0.4  # clipped at the bound
    assert best_cost == pytest.approx(0.01)
    assert all(PARAMETERS[k].low <= v <= PARAMETERS[k].high for values in seen for k, v in values.items())
    few = pattern_search(cost, start, max_evaluations=5)
    assert few[2] == 5


def test_factors_and_the_worst_one():
    spec = load_experiment("ham-position")
    ratios = factors(spec, "pid", "sine-0.25", {"rms_error_m": 0.514e-3, "max_abs_error_m": 0.2885e-3})
    assert ratios == pytest.approx({"rms_error_m": 2.0, "max_abs_error_m": 0.5})  # seed: 0.257, 0.577 mm
    assert "mean_error_m" not in factors(
        spec, "pid", "sine-0.25", {"mean_error_m": -1e-4}
    )  # signed: no factor
    assert worst_factor({"a": 0.25, "b": 3.0}) == 4.0
    assert math.isinf(worst_factor({}))


def test_held_out_files_name_their_calibration_table():
    with pytest.raises(ConfigError, match="ham-impedance"):
        actuator_of("ham-position")
    assert actuator_of("pam-case-study-1") == "pam"


def test_calibrate_refuses_a_file_without_a_table(capsys):
    assert main(["calibrate", "pam-case-study-2", "--out", "unused"]) == 2
    assert "pam-case-study-1" in capsys.readouterr().err


def test_realistic_stand_setting_in_a_file():
    document = tomllib.loads(builtin_path("pam-case-study-1").read_text(encoding="utf-8"))
    document["stand"]["realistic"] = True
    spec = parse_experiment(document, "test", builtin_path("pam-case-study-1").parent)
    assert spec.sensors.valve_dead_band == 0.2 and spec.plant.valve.supply_droop == 0.05
    document["stand"]["realistic"] = "yes"
    with pytest.raises(ConfigError, match="stand.realistic"):
        parse_experiment(document, "test", builtin_path("pam-case-study-1").parent)
    document["stand"]["realistic"] = False
    document["stand"]["calibration"] = "nope"
    with pytest.raises(ConfigError, match="stand.calibration"):
        calibrated_spec(parse_experiment(document, "test", builtin_path("pam-case-study-1").parent))


def _outcome(spec, scale):
    """An outcome whose every run reports the seed's numbers times ``scale`` (no run made)."""
    from famsim.experiments.run import SEED_UNITS, TUNED, ExperimentOutcome, RunOutcome

    runs = []
    for reported in spec.reported:
        law = _law(spec, reported.law)
        for kind, gains in ((SEED_UNITS, law.seed_units_gains), (TUNED, law.tuning_start)):
            metrics = {k: v * scale[kind] for k, v in reported.metrics.items()}
            runs.append(
                RunOutcome(spec.name, law.name, reported.trajectory, kind, gains, "success", "", metrics)
            )
    return ExperimentOutcome(spec, runs, {}, 0.0)


def test_the_report_judges_the_factors_it_is_given():
    from famsim.experiments.report import render_calibration
    from famsim.experiments.run import SEED_UNITS, TUNED

    spec = load_experiment("ham-position")  # held out, PID and SMC both must track
    ideal = _outcome(spec, {SEED_UNITS: 1.5, TUNED: 0.1})
    calibrated = _outcome(spec, {SEED_UNITS: 2.5, TUNED: 0.5})
    text = "\n".join(render_calibration([(ideal, calibrated)], load_calibrations()))
    assert (
        "ham-position/pid, seed gains on the calibrated stand: worst factor 2.5, **misses** the factor 2 on sine-0.25 (x2.5)"
        in text
    )
    assert (
        "ham-position/smc (held out), tuned on the calibrated stand: worst factor 2, within the factor 3"
        in text
    )
    assert "| pid | sine-0.25 | rms error x1.5, max abs error x1.5 | rms error x2.5" in text
    # each law at the same multiple of its own seed numbers: the seed's ordering carries over
    row = "| SMC lowers RMS error against PID on every HAM position trajectory. | holds | holds | holds | holds |"
    assert row in text


def test_a_stands_file_with_an_unknown_parameter_is_refused(tmp_path):
    path = tmp_path / "stands.toml"
    path.write_text(
        '[ham]\nfitted_on = "ham-impedance"\nvalve_capacity = 1\nvalve_spring = 3\n'
        'cost = 0.1\nruns = 3\ncommand = "x"\n',
        encoding="utf-8",
    )
    with pytest.raises(ConfigError, match="valve_spring"):
        load_calibrations(path)
    path.write_text(
        '[ham]\nfitted_on = "ham-impedance"\nvalve_laminar_drop = "0.2 MPa"\ncost = 0.1\nruns = 3\ncommand = "x"\n',
        encoding="utf-8",
    )
    assert load_calibrations(path)["ham"].values == {"valve_laminar_drop": pytest.approx(2e5)}
