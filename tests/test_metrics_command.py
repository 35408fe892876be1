"""Command-activity metrics against hand-computed values on synthetic commands."""

import math

import numpy as np
import pytest

from famsim.metrics import (
    VALVE_DEADBAND_SHARE,
    command_activity,
    high_frequency_fraction,
    saturated_fraction,
    sign_changes,
    valve_following,
)

PERIOD = 1e-3  # [s] 1 kHz samples, as the experiments' controllers
LIMIT = 10.0  # [V]


def _time(duration: float) -> np.ndarray:
    return np.arange(round(duration / PERIOD) + 1) * PERIOD


def test_a_square_wave_at_the_limit_is_saturated_throughout_and_changes_sign_twice_a_period():
    time = _time(2.0)  # 2001 samples
    square = LIMIT * np.where((np.arange(time.size) // 100) % 2 == 0, 1.0, -1.0)  # 5 Hz, +-10 V
    activity = command_activity(time, square, limit=LIMIT, valve_bandwidth=100.0)
    assert activity.saturated_fraction == 1.0
    # edges at samples 100, 200, ..., 2000; the spool crosses the dead band one sample after
    # each, so the last edge (the last sample) has no reversal yet: 19 in 2 s
    assert activity.sign_changes_per_s == pytest.approx(19 / 2.0)
    # each edge jumps 20 V
    assert activity.command_variation_V_per_s == pytest.approx(20 * 20.0 / 2.0)


def test_a_sine_changes_sign_at_twice_its_frequency_and_varies_by_four_amplitudes_a_period():
    frequency, amplitude = 3.0, 2.0
    time = _time(4.0)
    command = amplitude * np.sin(2 * math.pi * frequency * time + 0.1)
    activity = command_activity(time, command, limit=LIMIT)
    assert activity.saturated_fraction == 0.0
    assert activity.sign_changes_per_s == pytest.approx(
        2 * frequency, abs=1 / 4.0
    )  # +-1 crossing at the ends
    assert activity.command_variation_V_per_s == pytest.approx(4 * amplitude * frequency, rel=1e-3)
    assert activity.command_hf_fraction is None  # no valve bandwidth given


def test_saturated_fraction_counts_the_samples_at_either_limit():
    command = np.array([10.0, -10.0, 9.0, 0.0, 10.0, 3.0, -9.99, -10.0])
    assert saturated_fraction(command, LIMIT) == pytest.approx(4 / 8)


def test_noise_inside_the_dead_band_does_not_count_as_sign_changes():
    band = VALVE_DEADBAND_SHARE * LIMIT
    rng = np.random.default_rng(3)
    noise = rng.uniform(-0.9 * band, 0.9 * band, 5000)
    assert sign_changes(noise, band) == 0
    # crossing the whole band counts, wherever the excursions stop inside it
    command = 5.0 * np.array([0.5, 0.05, -0.05, -0.5, -0.02, 0.02, -0.3, 0.4])  # sides + . . - . . - +
    assert sign_changes(command, band) == 2


def test_high_frequency_share_of_two_sines_is_their_power_ratio():
    time = _time(1.0)[:-1]  # 1000 samples: whole periods of 10 Hz and 200 Hz
    low = 3.0 * np.sin(2 * math.pi * 10.0 * time)
    high = 1.0 * np.sin(2 * math.pi * 200.0 * time)
    share = high_frequency_fraction(5.0 + low + high, PERIOD, 100.0)  # the mean does not count
    assert share == pytest.approx(1.0 / (9.0 + 1.0), rel=1e-9)
    assert high_frequency_fraction(low, PERIOD, 100.0) == pytest.approx(0.0, abs=1e-12)


def test_high_frequency_share_of_a_square_wave_follows_its_fourier_series():
    """A sampled +-1 square wave of period N samples has DFT coefficients of magnitude
    2 / (N sin(pi k / N)) at its odd harmonics k (and their mirrors N - k), none at even
    ones. Of a 10 Hz wave at 1 kHz (N = 100), harmonics 1 to 9 lie at or below 100 Hz.
    Close to the continuous series, 8 / (pi n)^2 of the power in harmonic n, too."""
    samples = 1000
    square = np.where((np.arange(samples) // 50) % 2 == 0, 1.0, -1.0)
    period = 100
    below = sum(2 * (2.0 / (period * math.sin(math.pi * k / period))) ** 2 for k in (1, 3, 5, 7, 9))
    share = high_frequency_fraction(square, PERIOD, 100.0)
    assert share == pytest.approx(1.0 - below, rel=1e-9)
    continuous = 1.0 - sum(8.0 / (math.pi * n) ** 2 for n in (1, 3, 5, 7, 9))
    assert share == pytest.approx(continuous, rel=0.05)


def test_high_frequency_share_is_undefined_without_a_bandwidth_or_above_nyquist():
    command = np.sin(np.arange(100.0))
    assert high_frequency_fraction(command, PERIOD, 0.0) is None
    assert high_frequency_fraction(command, PERIOD, 500.0) is None
    assert high_frequency_fraction(np.full(10, 4.0), PERIOD, 100.0) == 0.0


def test_bad_inputs_are_named():
    with pytest.raises(ValueError, match="limit"):
        saturated_fraction(np.ones(3), 0.0)
    with pytest.raises(ValueError, match="command"):
        command_activity(_time(1.0), np.ones(5), limit=LIMIT)
    with pytest.raises(ValueError, match="non-finite"):
        command_activity(_time(0.002), np.array([0.0, np.nan, 1.0]), limit=LIMIT)


def test_the_valve_follows_a_step_as_a_first_order_lag_exactly():
    bandwidth = 100.0  # [Hz]
    command = np.r_[0.0, np.full(60, 2.0)]  # 2 V from sample 1 on, held between samples
    following = valve_following(command, PERIOD, bandwidth)
    time = np.arange(command.size) * PERIOD
    expected = np.where(time >= PERIOD, 2.0 * (1.0 - np.exp(-2 * math.pi * bandwidth * (time - PERIOD))), 0.0)
    assert np.max(np.abs(following - expected)) < 1e-12
    assert np.array_equal(valve_following(command, PERIOD, 0.0), command)  # no lag: the command itself


def test_dither_inside_the_dead_band_is_not_a_reversal_but_a_limit_cycle_is():
    time = _time(2.0)
    rng = np.random.default_rng(5)
    dither = rng.uniform(-0.9, 0.9, time.size) * VALVE_DEADBAND_SHARE * LIMIT  # a well-tuned law at rest
    assert command_activity(time, dither, limit=LIMIT, valve_bandwidth=100.0).sign_changes_per_s == 0.0
    # a 43 Hz limit cycle of +-5 V (the PAM 39 mm SMC of issue 13): the 100 Hz valve follows it
    # with amplitude 5 / sqrt(1 + 0.43^2) = 4.6 V, far across the band, 86 reversals a second
    cycle = 5.0 * np.sin(2 * math.pi * 43.0 * time)
    activity = command_activity(time, cycle, limit=LIMIT, valve_bandwidth=100.0)
    assert activity.sign_changes_per_s == pytest.approx(86.0, abs=1.0)


def test_content_the_valve_cannot_follow_is_measured_by_its_rms_share_of_the_limit():
    """A 300 Hz sine of 1 V through a 100 Hz valve: the spool swings 1 / sqrt(1 + 3^2) = 0.32 V,
    inside the 0.5 V dead band (no reversal), but all of the command's power is above the valve
    bandwidth: its RMS, 1 / sqrt(2) V, is 7.1 % of the 10 V limit."""
    time = _time(1.0)[:-1]  # 1000 samples: whole periods
    command = 3.0 + 1.0 * np.sin(2 * math.pi * 300.0 * time + 0.3)
    activity = command_activity(time, command, limit=LIMIT, valve_bandwidth=100.0)
    assert activity.sign_changes_per_s == 0.0
    assert activity.command_hf_fraction == pytest.approx(1.0, rel=1e-9)
    assert activity.command_hf_rms_fraction == pytest.approx(1.0 / math.sqrt(2.0) / LIMIT, rel=1e-9)


def test_command_activity_is_the_public_functions_to_the_last_bit():
    """command_activity checks its inputs once and then runs the metrics' own arithmetic:
    every field must equal what the public functions give on the same command."""
    time = _time(3.0)
    rng = np.random.default_rng(8)
    command = np.clip(
        6.0 * np.sin(2.0 * np.pi * 1.5 * time) + 2.0 * rng.standard_normal(time.size), -LIMIT, LIMIT
    )
    activity = command_activity(time, command, limit=LIMIT, valve_bandwidth=100.0)
    period = (time[-1] - time[0]) / (time.size - 1)
    valve = valve_following(command, period, 100.0)
    assert activity.saturated_fraction == saturated_fraction(command, LIMIT) > 0.0
    assert activity.sign_changes_per_s == sign_changes(valve, VALVE_DEADBAND_SHARE * LIMIT) / 3.0
    assert activity.command_variation_V_per_s == float(np.sum(np.abs(np.diff(command)))) / 3.0
    share = high_frequency_fraction(command, period, 100.0)
    assert activity.command_hf_fraction == share > 0.0
    assert activity.command_hf_rms_fraction == math.sqrt(share * float(np.var(command))) / LIMIT
