"""The realistic stand's effects (issue 14), each against a hand value, and each off by default."""

import dataclasses

import numpy as np
import pytest

from famsim import plant as plant_model
from famsim.closed_loop import simulate_closed_loop
from famsim.config import load_plant
from famsim.control import Controller, Gains
from famsim.fluid import pneumatic, supply
from famsim.signal import (
    EstimatorSettings,
    SensorSettings,
    dead_band,
    jitter_steps,
    play,
    quantize,
)
from famsim.stand import ADC_COUNTS, REALISTIC_COMMAND_PATH, SimulatedStand, realistic_stand
from famsim.trajectory import reference_at, square_like

PERIOD, DT = 1e-3, 1e-4


def test_dead_band_passes_nothing_inside_and_keeps_full_scale():
    assert dead_band(0.19, 0.2, 10.0) == 0.0
    assert dead_band(-0.2, 0.2, 10.0) == 0.0
    # (|u| - d) u_max / (u_max - d): 5.1 V -> 4.9 * 10 / 9.8 = 5 V
    assert dead_band(5.1, 0.2, 10.0) == pytest.approx(5.0, rel=1e-12)
    assert dead_band(-10.0, 0.2, 10.0) == pytest.approx(-10.0, rel=1e-12)
    assert dead_band(3.3, 0.0, 10.0) == 3.3  # off: the command itself


def test_hysteresis_is_a_play_of_its_width():
    width = 0.4  # the spool trails the command by 0.2 V and holds across a 0.4 V reversal
    out = 0.0
    sequence = []
    for command in (0.1, 1.0, 0.9, 0.7, 0.5, 0.0):
        out = play(command, out, width)
        sequence.append(out)
    np.testing.assert_allclose(sequence, [0.0, 0.8, 0.8, 0.8, 0.7, 0.2], atol=1e-15)
    assert play(0.37, 0.1, 0.0) == 0.37


def test_dac_step_of_a_16_bit_card():
    step = REALISTIC_COMMAND_PATH["dac_resolution"]
    assert step == pytest.approx(20.0 / 65536)
    # 0.47 mV is 1.54 steps of 0.305 mV: it comes out as 2 steps
    assert quantize(4.7e-4, step) == pytest.approx(2 * 20.0 / 65536, rel=1e-12)
    assert quantize(-1.4e-4, step) == 0.0  # below half a step: 0


def test_supply_droop_at_a_given_opening():
    # 5 % droop at full opening, half open: 620 kPa * (1 - 0.025) = 604.5 kPa
    assert supply.drooped_supply(620e3, 0.05, 0.5) == pytest.approx(604.5e3, rel=1e-12)
    assert supply.drooped_supply(620e3, 0.0, 1.0) == 620e3
    plant = load_plant("pam-23mm-full")
    drooped = plant.replace(valve=dataclasses.replace(plant.valve, supply_droop=0.05)).compiled()
    p = plant.compiled()
    expected = pneumatic.orifice_valve_gain(
        200e3,
        1.0,
        p.valve.area_gain,
        p.valve.discharge_coefficient,
        p.fluid.supply_pressure * (1 - 0.025),
        p.fluid.atmospheric_pressure,
        p.fluid.temperature,
    )
    assert plant_model.valve_gain(200e3, 1.0, drooped, 0.5) == pytest.approx(expected, rel=1e-12)
    assert plant_model.valve_gain(200e3, 1.0, drooped, 0.5) < plant_model.valve_gain(200e3, 1.0, p, 0.5)
    # venting does not draw on the supply
    assert plant_model.valve_gain(200e3, -1.0, drooped, 0.5) == plant_model.valve_gain(200e3, -1.0, p, 0.5)


def test_the_valves_own_critical_ratio_reaches_the_plant():
    plant = load_plant("pam-23mm-full")
    own = plant.replace(valve=dataclasses.replace(plant.valve, critical_pressure_ratio=0.3)).compiled()
    ideal = plant.compiled()
    valve, fluid = plant.valve, plant.fluid
    for side, pressure in ((1.0, 400e3), (-1.0, 60e3)):
        expected = pneumatic.orifice_valve_gain(
            pressure,
            side,
            valve.area_gain,
            valve.discharge_coefficient,
            fluid.supply_pressure,
            fluid.atmospheric_pressure,
            fluid.temperature,
            0.3,
        )
        assert plant_model.valve_gain(pressure, side, own) == pytest.approx(expected, rel=1e-12)
        # near equalisation (r = 0.83 filling at 400 kPa, 0.62 venting at 60 kPa) b = 0.3 passes less
        assert plant_model.valve_gain(pressure, side, own) < plant_model.valve_gain(pressure, side, ideal)
    assert plant.valve.critical_pressure_ratio == 0.0  # the default: the ideal nozzle


def test_flow_asymmetry_scales_fill_up_and_vent_down():
    plant = load_plant("ham-a12-full")
    p = plant.compiled()
    skewed = plant.replace(valve=dataclasses.replace(plant.valve, flow_asymmetry=0.1)).compiled()
    for pressure in (0.3e6, 1.0e6):
        fill = plant_model.valve_gain(pressure, 1.0, p)
        vent = plant_model.valve_gain(pressure, -1.0, p)
        assert plant_model.valve_gain(pressure, 1.0, skewed) == pytest.approx(1.1 * fill, rel=1e-12)
        assert plant_model.valve_gain(pressure, -1.0, skewed) == pytest.approx(0.9 * vent, rel=1e-12)


def test_jitter_is_uniform_in_whole_steps_and_leaves_the_noise_alone():
    sensors = SensorSettings(timing_jitter=0.35e-3)  # 3.5 steps of 0.1 ms: up to 4 steps late
    late = jitter_steps(sensors, 5000, DT, 10, seed=3)
    assert late.min() == 0 and late.max() == 4
    assert np.bincount(late).min() > 800  # each of 0..4 about 1000 times
    np.testing.assert_array_equal(late, jitter_steps(sensors, 5000, DT, 10, seed=3))
    assert not jitter_steps(SensorSettings(), 50, DT, 10, seed=3).any()
    # never a whole sample late, however large the setting
    assert jitter_steps(SensorSettings(timing_jitter=5e-3), 100, DT, 10, seed=1).max() == 9


def test_realistic_stand_fills_only_what_is_off():
    plant = load_plant("pam-23mm-full")
    sensors = SensorSettings(position_resolution=1e-6, valve_dead_band=0.5)
    real_plant, real = realistic_stand(plant, sensors)
    assert real.valve_dead_band == 0.5  # the file's own value stays
    assert real.valve_hysteresis == REALISTIC_COMMAND_PATH["valve_hysteresis"]
    assert real.position_resolution == 1e-6  # an encoder is already quantised
    assert real.pressure_resolution == pytest.approx(plant.fluid.supply_pressure / ADC_COUNTS)
    assert real.force_resolution == pytest.approx(100.0 / ADC_COUNTS)
    assert real_plant.valve.flow_asymmetry == 0.1 and real_plant.valve.supply_droop == 0.05
    assert plant.valve.flow_asymmetry == 0.0 and plant.valve.supply_droop == 0.0  # the defaults: off


EFFECTS = SensorSettings(
    position_resolution=1e-6,
    pressure_noise=500.0,
    delay_samples=1,
    dac_resolution=20.0 / 4096,
    valve_dead_band=0.3,
    valve_hysteresis=0.2,
    timing_jitter=0.3e-3,
)


def _controller():
    return Controller(
        "qsmc",
        Gains(lam=20.0, q=1.0, eta=5.0, phi=0.05, kp=2e-4),
        PERIOD,
        EstimatorSettings(position_cutoff=300.0, derivative_cutoff=300.0),
    )


def test_the_stand_and_the_fused_loop_agree_with_every_effect_on():
    plant = load_plant("pam-23mm-linear")
    plant = plant.replace(valve=dataclasses.replace(plant.valve, bandwidth=100.0))
    trajectory = square_like(11.8e-3, 5.4e-3, 0.5, cycles=1)
    controller = _controller()
    fused = simulate_closed_loop(plant, controller, trajectory, sensors=EFFECTS, dt=DT, seed=5)
    assert fused.ok
    ideal = simulate_closed_loop(
        plant, controller, trajectory, sensors=dataclasses.replace(EFFECTS, **dict.fromkeys(
            ("dac_resolution", "valve_dead_band", "valve_hysteresis", "timing_jitter"), 0.0)),
        dt=DT, seed=5,
    )  # fmt: skip
    assert np.max(np.abs(fused.contraction - ideal.contraction)) > 1e-6  # the effects act
    # the valve's lag follows the dead band's output: it sits at 0 whenever |u| stayed inside it
    steps = int(round(PERIOD / DT))
    samples = fused.record.shape[0] - 1
    stand = SimulatedStand(
        plant, EFFECTS, sample_period=PERIOD, dt=DT, duration=trajectory.duration,
        initial_position=trajectory.initial_position,
    )  # fmt: skip
    measurement = stand.reset(5)
    state = controller.init(measurement)
    positions, commands = [stand.state[0]], []
    for k in range(samples):
        time = k * PERIOD
        command = controller.step_in_place(state, time, measurement, reference_at(trajectory.segments, time))
        measurement = stand.step(command)
        positions.append(stand.state[0])
        commands.append(stand.applied)
    np.testing.assert_array_equal(np.array(positions), fused.contraction)
    np.testing.assert_array_equal(np.array(commands), fused.command[:-1])
    # DAC: every applied command is a whole number of the card's steps
    counts = fused.command / EFFECTS.dac_resolution
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)
    assert steps == 10
