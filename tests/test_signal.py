"""Filters, the estimator and sensors."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import freqz, lfilter

from famsim import signal as sg

SAMPLE_PERIOD = 1e-3


def _response(block: np.ndarray, frequency: float, sample_period: float) -> complex:
    numerator = block[:4]
    denominator = np.concatenate([[1.0], block[4:]])
    _, h = freqz(numerator, denominator, worN=[frequency], fs=1.0 / sample_period)
    return h[0]


@pytest.mark.parametrize("cutoff, order", [(300.0, 3), (0.5, 3), (100.0, 1), (100.0, 3), (50.0, 2)])
def test_lowpass_has_unit_dc_gain_and_minus_3_db_at_its_cutoff(cutoff, order):
    block = sg.lowpass_coefficients(cutoff, SAMPLE_PERIOD, order)
    assert abs(_response(block, 0.0, SAMPLE_PERIOD)) == pytest.approx(1.0, abs=1e-8)
    gain_db = 20 * np.log10(abs(_response(block, cutoff, SAMPLE_PERIOD)))
    assert gain_db == pytest.approx(-3.0103, abs=0.01)


def test_filter_step_is_the_difference_equation():
    block = sg.lowpass_coefficients(30.0, SAMPLE_PERIOD, 3)
    values = np.random.default_rng(1).standard_normal(400)
    state = np.zeros(3)
    ours = np.array([sg.filter_step(block, 0, state, 0, v) for v in values])
    reference = lfilter(block[:4], np.concatenate([[1.0], block[4:]]), values)
    np.testing.assert_allclose(ours, reference, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("cutoff, order", [(5.0, 3), (0.5, 3), (100.0, 1), (50.0, 2)])
def test_a_settled_filter_holds_a_constant(cutoff, order):
    lpf = sg.LowPassFilter(cutoff, order, SAMPLE_PERIOD)
    np.testing.assert_allclose(lpf.run(np.full(50, 3.7)), 3.7, rtol=1e-9)


def test_a_settled_estimator_sees_no_motion():
    settings = sg.EstimatorSettings(
        position_cutoff=300.0, derivative_cutoff=100.0, derivative_order=1, observer_cutoff=0.5
    )
    out = _estimate(settings, np.full(200, 12.7e-3))
    np.testing.assert_allclose(out[:, 0], 12.7e-3, rtol=1e-12)
    assert np.max(np.abs(out[:, 1:5])) < 1e-9


def test_step_api_does_not_modify_its_state():
    lpf = sg.LowPassFilter(5.0, 2, SAMPLE_PERIOD)
    state = lpf.init(0.0)
    before = state.copy()
    output, after = lpf.step(state, 1.0)
    np.testing.assert_array_equal(state, before)
    assert 0.0 < output < 1.0 and not np.array_equal(after, before)


def test_a_cutoff_above_nyquist_is_refused():
    with pytest.raises(ValueError, match="Nyquist"):
        sg.lowpass_coefficients(600.0, SAMPLE_PERIOD, 3)


def _estimate(settings: sg.EstimatorSettings, positions: np.ndarray) -> np.ndarray:
    coefficients = settings.coefficients(SAMPLE_PERIOD)
    state = np.zeros(sg.ESTIMATOR_STATE)
    sg.estimator_settle(coefficients, state, positions[0], 0.0)
    return np.array([sg.estimator_step(coefficients, state, x, 0.0, SAMPLE_PERIOD) for x in positions])


def test_estimator_recovers_velocity_and_acceleration_of_a_parabola():
    time = np.arange(3000) * SAMPLE_PERIOD
    acceleration = 0.02
    positions = 0.5 * acceleration * time**2
    out = _estimate(sg.EstimatorSettings(position_cutoff=100.0, derivative_cutoff=100.0), positions)
    late = time > 1.0
    # a filter delays a ramp by its group delay; the acceleration of a parabola is exact once settled
    np.testing.assert_allclose(out[late, 2], acceleration, rtol=1e-6)
    lag = (acceleration * time[late] - out[late, 1]) / acceleration
    assert np.ptp(lag) < 1e-6 and 0.0 < lag[0] < 0.02  # a constant delay of a few ms


def test_observer_filter_slows_only_the_observer_outputs():
    time = np.arange(2000) * SAMPLE_PERIOD
    positions = 0.01 * np.sin(2 * np.pi * 2.0 * time)
    fast = _estimate(sg.EstimatorSettings(derivative_cutoff=200.0, observer_cutoff=0.5), positions)
    plain = _estimate(sg.EstimatorSettings(derivative_cutoff=200.0), positions)
    np.testing.assert_array_equal(fast[:, :3], plain[:, :3])
    assert np.max(np.abs(fast[1000:, 3])) < 0.05 * np.max(np.abs(plain[1000:, 3]))


def test_quantization_and_measurement():
    assert sg.quantize(1.26e-6, 1e-6) == pytest.approx(1e-6)
    assert sg.quantize(1.6e-6, 1e-6) == pytest.approx(2e-6)
    assert sg.quantize(-0.4e-6, 1e-6) == pytest.approx(0.0)
    assert sg.quantize(0.123, 0.0) == 0.123
    assert sg.measure(1.0, 0.0, 0.5, 2.0) == pytest.approx(2.0)


def test_noise_is_repeatable_under_a_seed():
    np.testing.assert_array_equal(sg.sensor_noise(100, 7), sg.sensor_noise(100, 7))
    assert not np.array_equal(sg.sensor_noise(100, 7), sg.sensor_noise(100, 8))
    assert sg.sensor_noise(20000, 3).std() == pytest.approx(1.0, abs=0.02)


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("position_noise", -1.0, "position_noise"),
        ("delay_samples", 21, "delay_samples"),
        ("delay_samples", -1, "delay_samples"),
        ("delay_samples", 1.5, "delay_samples"),
    ],
)
def test_bad_sensor_settings_are_refused(field, value, message):
    with pytest.raises(ValueError, match=message):
        sg.SensorSettings(**{field: value})
