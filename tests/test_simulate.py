"""Open-loop runs: grid checks, failure statuses, reference agreement, determinism."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from conftest import with_changes
from famsim.config import load_plant
from famsim.params import FrictionModel, Mounting
from famsim.rigs import slider
from famsim.simulate import SimulationError, Status, simulate_open_loop
from famsim.validation import square_wave


def test_refuses_a_command_period_that_is_not_a_whole_number_of_steps():
    p = load_plant("pam-23mm-linear").compiled()
    with pytest.raises(ValueError, match="whole multiple"):
        simulate_open_loop(p, slider.initial_state(), np.ones(10), 1e-3, 3e-4)
    with pytest.raises(ValueError, match="record period"):
        simulate_open_loop(p, slider.initial_state(), np.ones(10), 1e-3, 1e-4, record_period=2.5e-4)


def test_cavitation_without_entrained_air_stops_with_negative_pressure():
    """A HAM of pure oil, opened fully from rest, rings its oil column below vacuum."""
    plant = with_changes(load_plant("ham-a12-linear"), fluid={"air_fraction": 0.0})
    result = simulate_open_loop(plant.compiled(), slider.initial_state(), np.full(100, 10.0), 1e-3, 1e-5)
    assert result.status == Status.NEGATIVE_PRESSURE
    assert 0.0 < result.failure_time < 0.1
    assert result.failure_state[2] + plant.fluid.atmospheric_pressure < 0.0
    assert "t = " in result.message and "pressure" in result.message
    assert result.time[-1] <= result.failure_time  # no samples past the failure
    with pytest.raises(SimulationError) as caught:
        simulate_open_loop(
            plant.compiled(), slider.initial_state(), np.full(100, 10.0), 1e-3, 1e-5, raise_on_failure=True
        )
    assert caught.value.result.status == Status.NEGATIVE_PRESSURE


def test_with_entrained_air_the_same_run_completes():
    plant = load_plant("ham-a12-linear")
    result = simulate_open_loop(plant.compiled(), slider.initial_state(), np.full(100, 10.0), 1e-3, 1e-5)
    assert result.ok and result.pressure.min() > -plant.fluid.atmospheric_pressure


def test_overshooting_the_braid_limit_is_reported():
    """A soft, undamped, light muscle overshoots the neutral angle."""
    plant = with_changes(
        load_plant("pam-23mm-linear"), tube={"stiffness": 1.0}, load={"damping": 0.0, "moving_mass": 0.01}
    )
    result = simulate_open_loop(
        plant.compiled(), slider.initial_state(0.0, 0.0, 5e5), np.zeros(200), 1e-3, 1e-5
    )
    assert result.status == Status.BRAID_LIMIT
    assert result.failure_state[0] >= plant.geometry.contraction_limit * 0.999


def test_a_non_finite_state_is_reported_at_its_step():
    """A zero smoothing velocity (the config refuses it; the dataclass does not) makes the
    Coulomb friction 0/0 at rest: the first step is NaN and the run stops there."""
    plant = load_plant("pam-23mm-full")
    plant = with_changes(plant, friction={"model": FrictionModel.COULOMB, "smoothing_velocity": 0.0})
    result = simulate_open_loop(
        plant.compiled(), slider.initial_state(0.0, 0.0, 2e5), np.full(5, 1.0), 1e-3, 1e-4
    )
    assert result.status == Status.NON_FINITE
    assert result.failure_time == pytest.approx(1e-4)
    assert "non-finite" in result.message


def test_a_weak_braid_balloons_instead_of_failing():
    """Fibres too soft to carry 10 kPa: the volume grows faster than the pressure, the run completes."""
    plant = with_changes(load_plant("ham-a12-full"), braid={"fiber_modulus": 1e6})
    result = simulate_open_loop(plant.compiled(), slider.initial_state(), np.full(200, 10.0), 1e-3, 1e-4)
    assert result.ok
    assert result.pressure.max() < 1e4


@pytest.mark.parametrize("name", ["pam-23mm-full", "ham-a15-full"])
def test_rk4_agrees_with_the_adaptive_reference(name):
    plant = load_plant(name)
    commands = square_wave(2.0, plant.valve.max_command, 1.0, 1e-3)
    fast = simulate_open_loop(
        plant.compiled(), slider.initial_state(), commands, 1e-3, 1e-4, record_period=1e-3
    )
    reference = simulate_open_loop(
        plant.compiled(),
        slider.initial_state(),
        commands,
        1e-3,
        1e-4,
        record_period=1e-3,
        method="RK45",
        rtol=1e-9,
    )
    assert fast.ok and reference.ok
    assert fast.time.shape == reference.time.shape
    assert np.abs(fast.contraction - reference.contraction).max() < 2e-6  # m, of a ~30 mm stroke
    relative_pressure = np.abs(fast.pressure - reference.pressure).max() / plant.fluid.supply_pressure
    assert relative_pressure < 1e-3


def test_runs_are_deterministic():
    p = load_plant("ham-a12-full").compiled()
    commands = square_wave(1.0, 10.0, 1.0, 1e-3)
    first = simulate_open_loop(p, slider.initial_state(), commands, 1e-3, 1e-4)
    second = simulate_open_loop(p, slider.initial_state(), commands, 1e-3, 1e-4)
    assert np.array_equal(first.states, second.states)


def test_plain_python_path_matches_the_compiled_one():
    """FAMSIM_NOJIT=1 runs the same functions uncompiled; results agree to round-off."""
    script = (
        "import json, numpy as np\n"
        "from famsim.config import load_plant\n"
        "from famsim.rigs import slider\n"
        "from famsim.simulate import simulate_open_loop\n"
        "p = load_plant('pam-23mm-full').compiled()\n"
        "r = simulate_open_loop(p, slider.initial_state(), np.full(20, 10.0), 1e-3, 1e-4)\n"
        "print(json.dumps(r.states[-1].tolist()))\n"
    )
    env = {**os.environ, "FAMSIM_NOJIT": "1"}
    completed = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, env=env, check=True
    )
    plain = np.array(json.loads(completed.stdout))
    p = load_plant("pam-23mm-full").compiled()
    compiled = simulate_open_loop(p, slider.initial_state(), np.full(20, 10.0), 1e-3, 1e-4).states[-1]
    assert plain == pytest.approx(compiled, rel=1e-10, abs=1e-12)


@pytest.mark.parametrize("method", ["rk4", "RK45", "LSODA"])
def test_a_dropped_load_lands_on_the_hard_stop_and_stays(method):
    """A vented muscle released at 10 mm under a 5 kg hanging load falls onto x = 0 and rests
    there: no integrator lets it through the stop (seed 8.1.4: 0 <= x)."""
    plant = with_changes(
        load_plant("pam-23mm-linear"), load={"moving_mass": 5.0, "mounting": Mounting.HANGING}
    )
    result = simulate_open_loop(
        plant.compiled(),
        slider.initial_state(0.01, 0.0, 0.0),
        np.full(200, -10.0),
        1e-3,
        1e-4,
        method=method,
        record_period=1e-3,
    )
    assert result.ok
    assert result.contraction.min() >= 0.0
    landed = np.flatnonzero(result.contraction == 0.0)
    assert landed.size and 0.01 < result.time[landed[0]] < 0.05  # it fell, it did not start there
    # it stays: exactly for the fixed-step runner, within a rounding error for the adaptive ones
    resting = 0.0 if method == "rk4" else 1e-15
    assert np.all(result.contraction[landed[0] :] <= resting)
    assert np.all(np.abs(result.velocity[landed[0] :]) <= resting)


def test_the_reference_reports_a_failure_where_the_fixed_step_runner_does():
    plant = with_changes(
        load_plant("pam-23mm-linear"), tube={"stiffness": 1.0}, load={"damping": 0.0, "moving_mass": 0.01}
    )
    args = (
        plant.compiled(),
        slider.initial_state(0.0, 0.0, 5e5),
        np.r_[np.zeros(3), np.full(197, 1.0)],
        1e-3,
        1e-5,
    )
    fixed = simulate_open_loop(*args)
    reference = simulate_open_loop(*args, method="RK45", rtol=1e-9)
    assert fixed.status == reference.status == Status.BRAID_LIMIT
    assert reference.failure_time == pytest.approx(fixed.failure_time, abs=2e-5)
    assert reference.failure_state[0] == pytest.approx(plant.geometry.contraction_limit, rel=1e-6)
    assert reference.command.shape == reference.time.shape
    assert reference.time[-1] <= reference.failure_time


def test_refuses_a_run_that_is_not_a_whole_number_of_record_periods():
    p = load_plant("pam-23mm-linear").compiled()
    with pytest.raises(ValueError, match="record period"):
        simulate_open_loop(p, slider.initial_state(), np.ones(10), 1e-3, 1e-4, record_period=3e-3)
