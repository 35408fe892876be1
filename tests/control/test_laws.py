"""The laws on their nominal model: the sliding condition, the tracking bound, the
impedance they impose, PID against its analytic closed loop, and anti-windup."""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import with_changes
from famsim import plant as plant_model
from famsim.config import load_plant
from famsim.control import Controller, Gains, Measurement, base
from famsim.control.controller import controller_step
from famsim.signal import EstimatorSettings

EXACT = EstimatorSettings(exact=True)
NO_LIMIT = 1e9  # [V]: an unsaturated command, so the law's own algebra is what is tested


def _exact_step(controller: Controller, state, time, z, reference, p, tension=0.0, tension_rate=0.0):
    accel = plant_model.acceleration(time, z[0], z[1], z[2], p)
    return controller_step(
        controller.code,
        controller.gain_vector(),
        controller.filter_coefficients(),
        state,
        time,
        z[0],
        z[2],
        tension,
        reference,
        controller.sample_period,
        controller.model_tree(p),
        True,
        (z[0], z[1], accel, tension_rate),
    )


def _surface_rate(gains: Gains, error, error_rate, error_accel, error_jerk):
    rate = gains.lam**gains.q
    return error_jerk + 3 * rate * error_accel + 3 * rate**2 * error_rate + rate**3 * error


@pytest.mark.parametrize(
    "preset, law, reaching",
    [
        ("pam-23mm-linear", "smc", "proportional"),
        ("pam-23mm-full", "smc", "classical"),
        ("ham-a12-full", "ham-smc", "proportional"),
    ],
)
def test_model_based_smc_gives_sd_equal_to_minus_r_of_s(preset, law, reaching):
    """With exact f, g and states, sd = -r(s) at any state, so s sd <= 0 everywhere."""
    plant = load_plant(preset)
    p = plant.compiled()
    eta = 30.0 if reaching == "proportional" else 0.5
    gains = Gains(lam=40.0, eta=eta, phi=0.05, kp=1.0, reaching=reaching, max_command=NO_LIMIT)
    controller = Controller(law, gains, 1e-3, EXACT, model=plant)
    rng = np.random.default_rng(4)
    supply = plant.fluid.supply_pressure
    checked = 0
    for _ in range(40):
        z = np.array([rng.uniform(0.004, 0.02), rng.uniform(-0.05, 0.05), rng.uniform(0.2, 0.8) * supply])
        reference = (
            z[0] + rng.uniform(-2e-3, 2e-3),
            rng.uniform(-0.05, 0.05),
            rng.uniform(-0.5, 0.5),
            rng.uniform(-5, 5),
        )
        state = controller.init(Measurement(z[0]))
        state[base.INTEGRAL_ERROR] = rng.uniform(-1e-4, 1e-4)
        command, surface = _exact_step(controller, state, 0.0, z, reference, p)
        side = 1.0 if command >= 0 else -1.0
        f, g = plant_model.affine_form(0.0, z[0], z[1], plant_model.acceleration(0.0, *z, p), z[2], side, p)
        error = z[0] - reference[0]
        error_rate = z[1] - reference[1]
        error_accel = plant_model.acceleration(0.0, *z, p) - reference[2]
        error_jerk = f + g * command - reference[3]
        rate = _surface_rate(gains, error, error_rate, error_accel, error_jerk)
        lam = gains.lam
        expected_surface = (
            error_accel + 3 * lam * error_rate + 3 * lam**2 * error + lam**3 * state[base.INTEGRAL_ERROR]
        )  # int(e) already includes this sample
        assert surface == pytest.approx(expected_surface, rel=1e-9, abs=1e-12)
        reach = base.reaching_term(surface, gains.to_vector())
        assert rate == pytest.approx(-reach, rel=1e-6, abs=1e-6 * abs(reference[3]) + 1e-9)
        assert surface * rate <= 1e-12 * abs(surface)
        checked += 1
    assert checked == 40


def test_smic_gives_sd_equal_to_minus_r_of_s_with_a_spring_environment():
    plant = load_plant("ham-a12-full")
    plant = with_changes(plant, load={"environment_stiffness": 2000.0, "environment_rest_contraction": 0.002})
    p = plant.compiled()
    gains = Gains(
        kp=1.0,
        eta=25.4,
        phi=254.0,
        virtual_mass=0.45,
        virtual_damping=1.75,
        virtual_stiffness=876.0,
        reaching="classical",
        max_command=NO_LIMIT,
    )
    controller = Controller("smic", gains, 1e-3, EXACT, model=plant)
    rng = np.random.default_rng(9)
    for _ in range(30):
        z = np.array([rng.uniform(0.004, 0.02), rng.uniform(-0.05, 0.05), rng.uniform(1e6, 5e6)])
        reference = (
            z[0] + rng.uniform(-2e-3, 2e-3),
            rng.uniform(-0.05, 0.05),
            rng.uniform(-0.5, 0.5),
            rng.uniform(-5, 5),
        )
        tension = plant_model.interaction_force(0.0, z[0], p)
        tension_rate = plant.load.environment_stiffness * z[1]
        state = controller.init(Measurement(z[0], z[2], tension))
        command, surface = _exact_step(controller, state, 0.0, z, reference, p, tension, tension_rate)
        accel = plant_model.acceleration(0.0, *z, p)
        side = 1.0 if command >= 0 else -1.0
        f, g = plant_model.affine_form(0.0, z[0], z[1], accel, z[2], side, p)
        error_rate, error_accel = z[1] - reference[1], accel - reference[2]
        error_jerk = f + g * command - reference[3]
        force_rate = -tension_rate
        rate = (
            force_rate / gains.virtual_mass
            - error_jerk
            - (gains.virtual_damping * error_accel + gains.virtual_stiffness * error_rate)
            / gains.virtual_mass
        )
        reach = base.reaching_term(surface, gains.to_vector())
        assert rate == pytest.approx(-reach, rel=1e-6, abs=1e-6)
        assert surface * rate <= 1e-12 * abs(surface)


def test_smc_keeps_the_error_inside_the_boundary_layer_bound():
    """|s| <= phi implies |e| <= 2 phi / lam^2 [seed 6.17-6.18 with n - 1 = 3 on int(e)]."""
    from famsim.closed_loop import simulate_closed_loop
    from famsim.signal import SensorSettings
    from famsim.trajectory import square_like

    plant = load_plant("pam-23mm-linear")
    gains = Gains(lam=20.0, eta=50.0, phi=0.02, kp=1.0)
    controller = Controller("smc", gains, 1e-4, EXACT, model=plant)
    run = simulate_closed_loop(
        plant, controller, square_like(11.8e-3, 5.4e-3, 2.0, 1), sensors=SensorSettings(), dt=2e-5
    )
    assert run.ok, run.message
    assert np.max(np.abs(run.command)) < plant.valve.max_command  # the bound assumes no saturation
    assert np.max(np.abs(run.surface)) <= gains.phi
    bound = 2 * gains.phi / gains.lam**2
    assert np.max(np.abs(run.error)) <= bound
    assert np.max(np.abs(run.error)) > 0.0


def test_lic_holds_the_virtual_stiffness_under_a_constant_pull():
    """At rest LIC's command vanishes where F_int = Ke e: a pull of T lengthens by T / Ke."""
    from famsim.closed_loop import simulate_closed_loop
    from famsim.signal import SensorSettings
    from famsim.trajectory import hold

    pull = 60.0  # [N]
    plant = with_changes(
        load_plant("ham-a12-linear"),
        load={"disturbance_times": (0.0, 0.5), "disturbance_tensions": (0.0, pull)},
    )
    gains = Gains(kp=0.03, virtual_mass=0.0, virtual_damping=1e3, virtual_stiffness=20e3)
    controller = Controller("lic", gains, 1e-3, EXACT)
    run = simulate_closed_loop(plant, controller, hold(12.7e-3, 8.0), sensors=SensorSettings(), dt=1e-4)
    assert run.ok, run.message
    assert run.error[-1] == pytest.approx(-pull / gains.virtual_stiffness, rel=0.005)


def test_smic_holds_the_virtual_stiffness_under_a_constant_pull():
    from famsim.closed_loop import simulate_closed_loop
    from famsim.signal import SensorSettings
    from famsim.trajectory import hold

    pull = 60.0
    plant = with_changes(
        load_plant("ham-a12-full"),
        load={"disturbance_times": (0.0, 0.5), "disturbance_tensions": (0.0, pull)},
    )
    gains = Gains(kp=1.0, eta=20.0, phi=0.5, virtual_mass=2.0, virtual_damping=300.0, virtual_stiffness=20e3)
    controller = Controller("smic", gains, 1e-3, EXACT, model=plant)
    run = simulate_closed_loop(plant, controller, hold(12.7e-3, 4.0), sensors=SensorSettings(), dt=1e-4)
    assert run.ok, run.message
    assert run.error[-1] == pytest.approx(-pull / gains.virtual_stiffness, rel=0.02)


def _first_order_plant_run(controller: Controller, gain: float, pole: float, setpoint: float, steps: int):
    """``y' = -pole y + gain u`` stepped exactly (zero-order hold) under the controller."""
    period = controller.sample_period
    decay = math.exp(-pole * period)
    state = controller.init(Measurement(0.0))
    y, outputs, commands = 0.0, [], []
    for k in range(steps):
        u, state = controller.step(state, k * period, Measurement(y), (setpoint, 0.0, 0.0, 0.0))
        outputs.append(y)
        commands.append(u)
        y = decay * y + gain / pole * (1 - decay) * u
    return np.array(outputs), np.array(commands)


def test_pi_control_of_a_first_order_plant_matches_the_analytic_closed_loop():
    """P + I on ``y' = -a y + b u``: ``y'' + (a + b Kp) y' + b Ki y = b Ki r``, critically
    damped here (``a + b Kp = 2 w``, ``b Ki = w^2``); from ``y(0) = 0``, ``y'(0) = b Kp r``:
    ``y = r (1 - (1 + (a - w) t) exp(-w t))``."""
    gain, pole, setpoint = 2.0, 1.0, 1e-3
    omega = 20.0
    kp = (2 * omega - pole) / gain
    ki = omega**2 / gain
    controller = Controller("pid", Gains(kp=kp, ki=ki, kd=0.0, derivative_pole=100.0, max_command=1e9), 1e-5)
    outputs, _ = _first_order_plant_run(controller, gain, pole, setpoint, 40000)
    time = np.arange(outputs.size) * 1e-5
    analytic = setpoint * (1 - (1 + (pole - omega) * time) * np.exp(-omega * time))
    assert np.max(np.abs(outputs - analytic)) < 2e-3 * setpoint


def test_pid_derivative_is_the_filtered_derivative():
    """With Kp = Ki = 0, a ramp error e = -v t gives u -> Kd v (the filter's steady state)."""
    controller = Controller(
        "pid", Gains(kp=0.0, ki=0.0, kd=0.5, derivative_pole=100.0, max_command=1e9), 1e-4
    )
    state = controller.init(Measurement(0.0))
    speed = 0.02
    for k in range(2000):
        u, state = controller.step(state, k * 1e-4, Measurement(0.0), (speed * k * 1e-4, speed, 0.0, 0.0))
    assert u == pytest.approx(0.5 * speed, rel=1e-6)


def test_pid_integral_does_not_wind_up_while_saturated():
    controller = Controller(
        "pid", Gains(kp=1000.0, ki=5e4, kd=0.0, derivative_pole=100.0, max_command=1.0), 1e-3
    )
    state = controller.init(Measurement(0.0))
    for k in range(500):  # far from the set point, the output saturates
        u, state = controller.step(state, k * 1e-3, Measurement(0.0), (0.5, 0.0, 0.0, 0.0))
    assert u == 1.0
    # the output saturated at the first sample; the integral took that one step and no more
    assert state[base.INTEGRAL_ERROR] == pytest.approx(-0.5 * 1e-3)


def test_commands_stay_finite_and_within_saturation():
    plant = load_plant("pam-23mm-linear")
    controller = Controller(
        "smc", Gains(lam=40.0, eta=10.0, phi=0.05, kp=1.0, max_command=10.0), 1e-3, EXACT, model=plant
    )
    p = plant.compiled()
    # at rest at the supply pressure the valve has no authority left to fill (g = 0), and the
    # reference asks for more contraction
    from famsim.quasistatic import max_stroke

    stroke = max_stroke(plant.compiled(), plant.fluid.supply_pressure)
    z = np.array([stroke, 0.0, plant.fluid.supply_pressure])
    state = controller.init(Measurement(stroke))
    u, _ = _exact_step(controller, state, 0.0, z, (stroke + 2e-3, 0.0, 0.0, 0.0), p)
    assert u == 10.0  # the saturating command towards the reference, not NaN or inf


def test_qsmc_and_pismc_push_the_error_back():
    """Model-free laws: a positive error (too contracted) at rest asks to vent, and PISMC's
    integral of s adds to it over time."""
    from famsim.closed_loop import resting_state

    plant = load_plant("pam-23mm-linear")
    p = plant.compiled()
    z = resting_state(plant.compiled(), 0.011)  # at rest, 1 mm above the reference
    state_gains = Gains(lam=20.0, q=2.0, eta=10.0, phi=0.05, kp=1e-5)
    for law, gains in (("qsmc", state_gains), ("pismc", state_gains.replace(ki=50.0))):
        controller = Controller(law, gains, 1e-3, EXACT)
        state = controller.init(Measurement(z[0]))
        commands = []
        for k in range(50):
            u, _ = _exact_step(controller, state, k * 1e-3, z, (0.010, 0.0, 0.0, 0.0), p)
            commands.append(u)
        assert abs(commands[0]) < 10.0  # unsaturated, so the comparison below means something
        assert all(u < 0.0 for u in commands), law
        if law == "pismc":
            assert commands[-1] < commands[0]  # the integral grows the venting command


def test_unknown_law_and_missing_gain_are_refused():
    with pytest.raises(ValueError, match="unknown control law"):
        Controller("lqr", Gains(), 1e-3)
    with pytest.raises(ValueError, match="needs the gain 'eta'"):
        Controller("qsmc", Gains(lam=10.0, phi=1.0, kp=1.0), 1e-3)
    with pytest.raises(ValueError, match="model-based"):
        Controller("smc", Gains(lam=10.0, eta=1.0, phi=1.0, kp=1.0), 1e-3)
