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


def _reaching(surface: float, gains: Gains) -> float:
    """r(s) as MODEL.md 6 writes it, by hand: eta |s| sat(s/phi), or eta sat(s/phi)."""
    layer = min(1.0, max(-1.0, surface / gains.phi))
    return gains.eta * layer if gains.reaching == "classical" else gains.eta * abs(surface) * layer


def _plant_jerk(p, z, command: float) -> float:
    """xddd [m/s^3] of the plant under ``command``: the derivative of the plant's own
    acceleration along its own vector field, by a Richardson-extrapolated central difference
    (the affine form and the laws' algebra are not used)."""
    rates = np.array(plant_model.derivatives(0.0, z[0], z[1], z[2], command, p))

    def along(step: float) -> float:
        moved = z + step * rates
        return plant_model.acceleration(step, moved[0], moved[1], moved[2], p)

    def central(step: float) -> float:
        return (along(step) - along(-step)) / (2 * step)

    # a step that moves the pressure by at most 100 Pa (commands of the unlimited valve can be
    # large) and the contraction by at most 10 nm
    h = min(1e-6, 100.0 / max(abs(rates[2]), 1e-300), 1e-8 / max(abs(rates[0]), 1e-300))
    return (4 * central(h / 2) - central(h)) / 3


def _unlimited_valve(plant):
    """The plant with a valve that takes any command (the same flow per volt): the laws run
    unsaturated here."""
    valve = {"max_command": NO_LIMIT}
    if math.isfinite(plant.valve.max_area):  # the orifice and servo valves' gain is area per volt
        valve["max_area"] = plant.valve.max_area * NO_LIMIT / plant.valve.max_command
    return with_changes(plant, valve=valve)


@pytest.mark.parametrize(
    "preset, law, reaching, valve_scale",
    [
        ("pam-23mm-linear", "smc", "proportional", 1.0),
        ("pam-23mm-linear", "smc", "proportional", 1e-3),  # a weak valve: g below 1 m/(s^3 V)
        ("pam-23mm-full", "smc", "classical", 1.0),
        ("ham-a12-full", "ham-smc", "proportional", 1.0),
    ],
)
def test_model_based_smc_gives_sd_equal_to_minus_r_of_s(preset, law, reaching, valve_scale):
    """With exact states the plant's own jerk under the law's command makes
    sd = eddd + 3 lam edd + 3 lam^2 ed + lam^3 e equal to -r(s), so s sd <= 0 everywhere;
    the jerk is a finite difference of the plant's acceleration, r(s) written out here."""
    plant = load_plant(preset)
    if valve_scale != 1.0:
        plant = with_changes(plant, valve={"flow_gain": plant.valve.flow_gain * valve_scale})
    plant = _unlimited_valve(plant)
    p = plant.compiled()
    if valve_scale != 1.0:  # the case is what it says (a precondition, not the check)
        assert 0.0 < plant_model.affine_form(0.0, 0.01, 0.0, 0.0, 2e5, 1.0, p)[1] < 1.0
    eta = 30.0 if reaching == "proportional" else 0.5
    gains = Gains(lam=40.0, eta=eta, phi=0.05, kp=1.0, reaching=reaching, max_command=NO_LIMIT)
    controller = Controller(law, gains, 1e-3, EXACT, model=plant)
    rng = np.random.default_rng(4)
    supply = plant.fluid.supply_pressure
    lam = gains.lam
    for _ in range(40):
        z = np.array([rng.uniform(0.004, 0.02), rng.uniform(-0.05, 0.05), rng.uniform(0.2, 0.8) * supply])
        reference = (
            z[0] + rng.uniform(-2e-3, 2e-3),
            rng.uniform(-0.05, 0.05),
            rng.uniform(-0.5, 0.5),
            rng.uniform(-5, 5),
        )
        state = controller.init(Measurement(z[0]))
        prior = rng.uniform(-1e-4, 1e-4)
        state[base.INTEGRAL_ERROR] = prior
        command, surface = _exact_step(controller, state, 0.0, z, reference, p)
        accel = plant_model.acceleration(0.0, *z, p)
        error, error_rate, error_accel = z[0] - reference[0], z[1] - reference[1], accel - reference[2]
        error_jerk = _plant_jerk(p, z, command) - reference[3]
        integral = prior + error * 1e-3  # int(e) including this sample
        expected_surface = error_accel + 3 * lam * error_rate + 3 * lam**2 * error + lam**3 * integral
        assert surface == pytest.approx(expected_surface, rel=1e-9, abs=1e-12)
        rate = error_jerk + 3 * lam * error_accel + 3 * lam**2 * error_rate + lam**3 * error
        scale = (
            abs(error_jerk) + 3 * lam * abs(error_accel) + 3 * lam**2 * abs(error_rate) + lam**3 * abs(error)
        )
        assert rate == pytest.approx(-_reaching(surface, gains), abs=1e-6 * scale + 1e-9)


@pytest.mark.parametrize(
    "preset, pressures, model_knows_the_spring",
    [
        ("ham-a12-full", (1e6, 5e6), True),
        ("ham-a12-full", (1e6, 5e6), False),  # a bare model: the load cell's rate carries the spring
        ("pam-23mm-full", (1e5, 5e5), False),
    ],
)
def test_smic_gives_sd_equal_to_minus_r_of_s_with_a_spring_environment(
    preset, pressures, model_knows_the_spring
):
    """s = (F_int - F_d)/Me - edd - (Be ed + Ke e)/Me with F_int = -k_env (x - x_env): its
    rate under the plant's own jerk (finite difference) is -r(s), r(s) written out here;
    with a model that lacks the spring (a real law's) the measured force rate stands in for it."""
    bare = _unlimited_valve(load_plant(preset))
    plant = with_changes(bare, load={"environment_stiffness": 2000.0, "environment_rest_contraction": 0.002})
    p = plant.compiled()
    gains = Gains(
        kp=1.0,
        eta=25.4,
        phi=254.0,
        virtual_mass=0.45,
        virtual_damping=1.75,
        virtual_stiffness=876.0,
        desired_force=5.0,
        reaching="classical",
        max_command=NO_LIMIT,
    )
    controller = Controller("smic", gains, 1e-3, EXACT, model=plant if model_knows_the_spring else bare)
    rng = np.random.default_rng(9)
    k_env, rest = 2000.0, 0.002
    for _ in range(30):
        z = np.array([rng.uniform(0.004, 0.02), rng.uniform(-0.05, 0.05), rng.uniform(*pressures)])
        reference = (
            z[0] + rng.uniform(-2e-3, 2e-3),
            rng.uniform(-0.05, 0.05),
            rng.uniform(-0.5, 0.5),
            rng.uniform(-5, 5),
        )
        tension = k_env * (z[0] - rest)
        tension_rate = k_env * z[1]
        state = controller.init(Measurement(z[0], z[2], tension))
        command, surface = _exact_step(controller, state, 0.0, z, reference, p, tension, tension_rate)
        accel = plant_model.acceleration(0.0, *z, p)
        error, error_rate, error_accel = z[0] - reference[0], z[1] - reference[1], accel - reference[2]
        error_jerk = _plant_jerk(p, z, command) - reference[3]
        mass, damping, stiffness = gains.virtual_mass, gains.virtual_damping, gains.virtual_stiffness
        expected_surface = (
            (-tension - 5.0) / mass - error_accel - (damping * error_rate + stiffness * error) / mass
        )
        assert surface == pytest.approx(expected_surface, rel=1e-9)
        rate = -tension_rate / mass - error_jerk - (damping * error_accel + stiffness * error_rate) / mass
        scale = (
            abs(tension_rate / mass)
            + abs(error_jerk)
            + (damping * abs(error_accel) + stiffness * abs(error_rate)) / mass
        )
        assert rate == pytest.approx(-_reaching(surface, gains), abs=1e-6 * scale + 1e-9)
        assert surface * rate <= 1e-6 * scale * abs(surface)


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
