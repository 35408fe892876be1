"""Signal conditioning and sensors of a simulated test stand [MODEL.md 6, seed 7.1, 7.2.2].

Discrete low-pass filters (Butterworth, first to third order, bilinear transform with the
cutoff pre-warped), filtered numerical differentiation, and the sensors: an encoder that
quantizes, a string potentiometer with noise, a load cell and a pressure transducer.

A filter is a block of seven coefficients ``b0 b1 b2 b3 a1 a2 a3`` (a lower order leaves the
tail zero) and three states, run in transposed direct form II. The estimator chains them the
way the seed's stands did: the measured position through LPF1, its difference quotient
through a derivative filter (velocity), again (acceleration), and optionally a second, slower
filter on those for the model observer (the seed's LPF2), plus the load cell's rate.

Randomness is never drawn inside the loop: :func:`sensor_noise` draws every sample's noise
up front from one seeded generator, so a run is repeatable and batches stay independent.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from famsim._jit import njit
from famsim.fields import declared

FILTER_COEFFICIENTS = 7  # b0 b1 b2 b3 a1 a2 a3
FILTER_STATES = 3
MAX_FILTER_ORDER = 3


def lowpass_coefficients(cutoff: float, sample_period: float, order: int) -> np.ndarray:
    """Butterworth low-pass of ``order`` (1-3) at ``cutoff`` [Hz], sampled every
    ``sample_period`` [s], as the seven-coefficient block; ``cutoff = 0`` passes through.

    The bilinear transform with pre-warping puts the -3 dB point exactly at ``cutoff``.
    Designs are remembered: scipy's design costs about 0.25 ms, a run's whole loop 30 ms.
    """
    return np.array(_designed(float(cutoff), float(sample_period), int(order)))


@lru_cache(maxsize=256)
def _designed(cutoff: float, sample_period: float, order: int) -> tuple[float, ...]:
    block = np.zeros(FILTER_COEFFICIENTS)
    if cutoff == 0.0:
        block[0] = 1.0
        return tuple(block)
    nyquist = 0.5 / sample_period
    if not 0.0 < cutoff < nyquist:
        raise ValueError(
            f"a filter cutoff of {cutoff:g} Hz does not fit a {1 / sample_period:g} Hz sample rate; "
            f"choose a cutoff between 0 and {nyquist:g} Hz (the Nyquist frequency)"
        )
    if order not in (1, 2, 3):
        raise ValueError(f"filter order must be 1, 2 or 3 (got {order})")
    from scipy.signal import butter

    numerator, denominator = butter(order, cutoff, btype="low", fs=1.0 / sample_period)
    numerator, denominator = numerator / denominator[0], denominator / denominator[0]
    # at low cutoffs the coefficients lose digits to rounding; rescale for a DC gain of exactly 1
    numerator = numerator * (denominator.sum() / numerator.sum())
    block[: order + 1] = numerator
    block[4 : 4 + order] = denominator[1:]
    return tuple(block)


@njit
def filter_step(
    coefficients: np.ndarray, offset: int, state: np.ndarray, state_offset: int, value: float
) -> float:
    """One sample of the filter whose coefficients start at ``offset`` and whose three
    states start at ``state_offset``; updates the states in place, returns the output."""
    c, s = offset, state_offset
    if coefficients[c + 1] == 0.0 and coefficients[c + 4] == 0.0:  # a cutoff of 0: pass through, no state
        return coefficients[c] * value
    output = coefficients[c] * value + state[s]
    state[s] = coefficients[c + 1] * value - coefficients[c + 4] * output + state[s + 1]
    state[s + 1] = coefficients[c + 2] * value - coefficients[c + 5] * output + state[s + 2]
    state[s + 2] = coefficients[c + 3] * value - coefficients[c + 6] * output
    return output


@njit
def filter_settle(
    coefficients: np.ndarray, offset: int, state: np.ndarray, state_offset: int, value: float
) -> None:
    """Set the states as if ``value`` had been the input forever (output = input at DC)."""
    c, s = offset, state_offset
    gain = (coefficients[c] + coefficients[c + 1] + coefficients[c + 2] + coefficients[c + 3]) / (
        1.0 + coefficients[c + 4] + coefficients[c + 5] + coefficients[c + 6]
    )
    output = gain * value
    state[s + 2] = coefficients[c + 3] * value - coefficients[c + 6] * output
    state[s + 1] = coefficients[c + 2] * value - coefficients[c + 5] * output + state[s + 2]
    state[s] = coefficients[c + 1] * value - coefficients[c + 4] * output + state[s + 1]


@dataclass(frozen=True)
class LowPassFilter:
    """A discrete Butterworth low-pass as an explicit-state object (DESIGN.md principle 2).

    ``cutoff`` [Hz] (0: pass through), ``order`` 1-3, ``sample_period`` [s].
    """

    cutoff: float
    order: int
    sample_period: float

    @property
    def coefficients(self) -> np.ndarray:
        return lowpass_coefficients(self.cutoff, self.sample_period, self.order)

    def init(self, value: float = 0.0) -> np.ndarray:
        """A state at rest at ``value``."""
        state = np.zeros(FILTER_STATES)
        filter_settle(self.coefficients, 0, state, 0, float(value))
        return state

    def step(self, state: np.ndarray, value: float) -> tuple[float, np.ndarray]:
        """``(output, new_state)``; ``state`` is not modified."""
        new_state = np.array(state, dtype=float)
        return filter_step(self.coefficients, 0, new_state, 0, float(value)), new_state

    def run(self, values: np.ndarray) -> np.ndarray:
        """Filter a whole sequence, starting at rest at its first value."""
        coefficients = self.coefficients
        values = np.asarray(values, dtype=float)
        state = self.init(values[0])
        return np.array([filter_step(coefficients, 0, state, 0, v) for v in values])


# ---- the estimator: filters on the measured signals --------------------------------------------
# Filter blocks of the estimator, in its coefficient array.
(
    POSITION_FILTER,
    VELOCITY_FILTER,
    ACCELERATION_FILTER,
    OBSERVER_VELOCITY_FILTER,
    OBSERVER_ACCELERATION_FILTER,
    FORCE_RATE_FILTER,
) = range(6)
ESTIMATOR_FILTERS = 6
ESTIMATOR_COEFFICIENTS = ESTIMATOR_FILTERS * FILTER_COEFFICIENTS
# Estimator state: three states per filter, then the previous filtered position, velocity and force.
PREVIOUS_POSITION = ESTIMATOR_FILTERS * FILTER_STATES
PREVIOUS_VELOCITY = PREVIOUS_POSITION + 1
PREVIOUS_FORCE = PREVIOUS_POSITION + 2
ESTIMATOR_STATE = PREVIOUS_POSITION + 3


@dataclass(frozen=True)
class EstimatorSettings:
    """How a controller turns measurements into the states its law needs.

    Cutoffs in Hz (0: no filter). ``position_cutoff`` is LPF1 on the measured position;
    ``derivative_cutoff`` filters each difference quotient (velocity, acceleration, load-cell
    rate) with a filter of ``derivative_order``; ``observer_cutoff`` (the seed's LPF2) filters
    the velocity and acceleration once more for the model observer ``f_hat, g_hat`` only.
    ``exact = True`` bypasses all of it and hands the law the plant's true states: for tests
    of the laws themselves, not a real stand.
    """

    position_cutoff: float = declared(
        0.0, unit="Hz", example='"300 Hz"', description="LPF1 on the measured position (0: none)", minimum=0.0
    )
    position_order: int = declared(
        3, unit="", example="3", description="its order (1-3)", minimum=1.0, maximum=3.0, integer=True
    )
    derivative_cutoff: float = declared(
        0.0,
        unit="Hz",
        example='"300 Hz"',
        description="filter on the difference quotients (0: none)",
        minimum=0.0,
    )
    derivative_order: int = declared(
        3, unit="", example="3", description="its order (1-3)", minimum=1.0, maximum=3.0, integer=True
    )
    observer_cutoff: float = declared(
        0.0,
        unit="Hz",
        example='"0.5 Hz"',
        description="LPF2 on the observer's derivatives (0: none)",
        minimum=0.0,
    )
    observer_order: int = declared(
        3, unit="", example="3", description="its order (1-3)", minimum=1.0, maximum=3.0, integer=True
    )
    exact: bool = declared(
        False,
        unit=None,
        example="false",
        description="hand the law the plant's true states (simulation only)",
        in_toml=False,
    )

    def coefficients(self, sample_period: float) -> np.ndarray:
        """The estimator's six filter blocks, flattened."""
        blocks = [
            lowpass_coefficients(self.position_cutoff, sample_period, self.position_order),
            lowpass_coefficients(self.derivative_cutoff, sample_period, self.derivative_order),
            lowpass_coefficients(self.derivative_cutoff, sample_period, self.derivative_order),
            lowpass_coefficients(self.observer_cutoff, sample_period, self.observer_order),
            lowpass_coefficients(self.observer_cutoff, sample_period, self.observer_order),
            lowpass_coefficients(self.derivative_cutoff, sample_period, self.derivative_order),
        ]
        return np.concatenate(blocks)


@njit
def estimator_settle(coefficients: np.ndarray, state: np.ndarray, position: float, force: float) -> None:
    """Start the estimator at rest at ``position`` [m] with load-cell force ``force`` [N]."""
    filter_settle(
        coefficients, POSITION_FILTER * FILTER_COEFFICIENTS, state, POSITION_FILTER * FILTER_STATES, position
    )
    for block in (
        VELOCITY_FILTER,
        ACCELERATION_FILTER,
        OBSERVER_VELOCITY_FILTER,
        OBSERVER_ACCELERATION_FILTER,
        FORCE_RATE_FILTER,
    ):
        filter_settle(coefficients, block * FILTER_COEFFICIENTS, state, block * FILTER_STATES, 0.0)
    state[PREVIOUS_POSITION] = position
    state[PREVIOUS_VELOCITY] = 0.0
    state[PREVIOUS_FORCE] = force


@njit
def _filtered(coefficients: np.ndarray, block: int, state: np.ndarray, value: float) -> float:
    return filter_step(coefficients, block * FILTER_COEFFICIENTS, state, block * FILTER_STATES, value)


@njit
def estimator_step(
    coefficients: np.ndarray, state: np.ndarray, position: float, force: float, sample_period: float
):
    """One sample of the estimator.

    Returns ``(x [m], xd [m/s], xdd [m/s^2], observer xd, observer xdd, force rate [N/s])``.
    """
    filtered_position = _filtered(coefficients, POSITION_FILTER, state, position)
    velocity = _filtered(
        coefficients, VELOCITY_FILTER, state, (filtered_position - state[PREVIOUS_POSITION]) / sample_period
    )
    acceleration = _filtered(
        coefficients, ACCELERATION_FILTER, state, (velocity - state[PREVIOUS_VELOCITY]) / sample_period
    )
    observer_velocity = _filtered(coefficients, OBSERVER_VELOCITY_FILTER, state, velocity)
    observer_acceleration = _filtered(coefficients, OBSERVER_ACCELERATION_FILTER, state, acceleration)
    force_rate = _filtered(
        coefficients, FORCE_RATE_FILTER, state, (force - state[PREVIOUS_FORCE]) / sample_period
    )
    state[PREVIOUS_POSITION] = filtered_position
    state[PREVIOUS_VELOCITY] = velocity
    state[PREVIOUS_FORCE] = force
    return filtered_position, velocity, acceleration, observer_velocity, observer_acceleration, force_rate


# ---- sensors -------------------------------------------------------------------------------------
# Slots of the sensor vector the runner reads.
(
    POSITION_RESOLUTION,
    POSITION_NOISE,
    PRESSURE_RESOLUTION,
    PRESSURE_NOISE,
    FORCE_RESOLUTION,
    FORCE_NOISE,
    DELAY_SAMPLES,
    DAC_RESOLUTION,
    VALVE_DEAD_BAND,
    VALVE_HYSTERESIS,
    TIMING_JITTER,
) = range(11)
SENSOR_SLOTS = 11
NOISE_CHANNELS = 3  # position, pressure, force

MAX_DELAY_SAMPLES = 20
"""The longest computational delay a stand takes, in samples (20 ms at 1 kHz: a PC/DAQ loop
delays its command by 1-3 samples; past 20 a delay is a different stand, not a latency)."""


@dataclass(frozen=True)
class SensorSettings:
    """The stand's sensors and its command path: what lies between the plant and the law.

    ``position_resolution`` [m]: encoder count (0: continuous); ``position_noise`` [m]:
    standard deviation of white noise (a string potentiometer); the same pair for the
    pressure transducer [Pa] and the load cell [N] (a resolution is also how an ADC's
    quantisation is given: its step in the sensor's unit). ``delay_samples`` (0 to
    :data:`MAX_DELAY_SAMPLES`): the computational delay, the command the law computes at
    sample k is applied over sample k + N (N = ``delay_samples``), and over samples 0 to N - 1
    the applied command is 0 V (:func:`delayed_command`).

    The command path [reconstructed stand effects, each off at 0]: ``dac_resolution`` [V],
    the output card's step (the command is rounded to it); ``valve_hysteresis`` [V], the
    width of the valve's hysteresis loop (a play operator: after a reversal the command
    travels this far before the spool follows); ``valve_dead_band`` [V], the half-width of
    the spool's overlap, inside which no flow passes (outside it the opening rises from 0 to
    full at ``u_max``, :func:`dead_band`); ``timing_jitter`` [s], the largest delay of a
    sample's command update past its sample instant (uniform, in whole integrator steps,
    drawn up front from the run's seed: :func:`jitter_steps`). The hysteresis and dead band
    act on the command the valve's lag follows, not after the lag: with the lag's smoothing,
    the difference is a fraction of a sample.
    """

    position_resolution: float = declared(
        0.0, unit="m", example='"1 um"', description="encoder count (0: continuous)", minimum=0.0
    )
    position_noise: float = declared(
        0.0,
        unit="m",
        example='"10 um"',
        description="standard deviation of white noise on the position",
        minimum=0.0,
    )
    pressure_resolution: float = declared(
        0.0, unit="Pa", example='"0.1 kPa"', description="pressure transducer resolution", minimum=0.0
    )
    pressure_noise: float = declared(
        0.0,
        unit="Pa",
        example='"0.5 kPa"',
        description="standard deviation of white noise on the pressure",
        minimum=0.0,
    )
    force_resolution: float = declared(
        0.0, unit="N", example='"0.01 N"', description="load cell resolution", minimum=0.0
    )
    force_noise: float = declared(
        0.0,
        unit="N",
        example='"0.1 N"',
        description="standard deviation of white noise on the load cell",
        minimum=0.0,
    )
    delay_samples: int = declared(
        0,
        unit="",
        example="1",
        description="computational delay of the command [samples]: the law's command at k acts over k + N",
        minimum=0.0,
        maximum=float(MAX_DELAY_SAMPLES),
        integer=True,
    )
    dac_resolution: float = declared(
        0.0,
        unit="V",
        example='"0.305 mV"',
        description="output card's step; the command is rounded to it (0: continuous) [stand effect]",
        minimum=0.0,
    )
    valve_dead_band: float = declared(
        0.0,
        unit="V",
        example='"0.2 V"',
        description="half-width of the valve's dead band (0: none) [reconstructed stand effect]",
        minimum=0.0,
    )
    valve_hysteresis: float = declared(
        0.0,
        unit="V",
        example='"0.1 V"',
        description="width of the valve's hysteresis loop (0: none) [reconstructed stand effect]",
        minimum=0.0,
    )
    timing_jitter: float = declared(
        0.0,
        unit="s",
        example='"0.1 ms"',
        description="largest late update of the command within a sample (0: none) [stand effect]",
        minimum=0.0,
    )

    def __post_init__(self) -> None:
        for name in (
            "position_resolution",
            "position_noise",
            "pressure_resolution",
            "pressure_noise",
            "force_resolution",
            "force_noise",
            "dac_resolution",
            "valve_dead_band",
            "valve_hysteresis",
            "timing_jitter",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"sensor {name} must be zero or positive (got {value!r})")
        delay = self.delay_samples
        if isinstance(delay, float | np.floating) and math.isfinite(delay) and delay == int(delay):
            object.__setattr__(self, "delay_samples", int(delay))  # a sweep's values are floats
        check_delay_samples(self.delay_samples, "sensor delay_samples")

    def to_vector(self) -> np.ndarray:
        return np.array(
            [
                self.position_resolution,
                self.position_noise,
                self.pressure_resolution,
                self.pressure_noise,
                self.force_resolution,
                self.force_noise,
                float(self.delay_samples),
                self.dac_resolution,
                self.valve_dead_band,
                self.valve_hysteresis,
                self.timing_jitter,
            ]
        )

    @property
    def noisy(self) -> bool:
        """Whether any sensor adds noise (the seeded draw is skipped otherwise)."""
        return self.position_noise != 0.0 or self.pressure_noise != 0.0 or self.force_noise != 0.0

    @property
    def shapes_command(self) -> bool:
        """Whether the valve's dead band or hysteresis acts (the loop skips them otherwise)."""
        return self.valve_dead_band > 0.0 or self.valve_hysteresis > 0.0


def check_delay_samples(value: object, where: str) -> None:
    """Refuse a ``delay_samples`` that is not a whole number from 0 to
    :data:`MAX_DELAY_SAMPLES` (``where`` names the field in the one-line error)."""
    if (
        isinstance(value, bool)
        or not isinstance(value, int | np.integer)
        or not (0 <= value <= MAX_DELAY_SAMPLES)
    ):
        raise ValueError(
            f"{where} must be a whole number of samples from 0 to {MAX_DELAY_SAMPLES} (got {value!r}); "
            "give the controller's latency in samples, e.g. 1"
        )


@njit
def delayed_command(history: np.ndarray, sample: int, delay: int, command: float) -> float:
    """The command applied over ``sample`` [V] with a computational delay of ``delay``
    samples: the law's ``command`` of ``sample - delay``, 0 before it (``delay`` 0: ``command``
    itself). ``history`` (at least ``delay`` slots, zeros at the run's start) is the ring the
    law's commands wait in: slot ``sample % delay`` holds the command of ``sample - delay``,
    which leaves it as this sample's enters. With ``delay`` 1 this is exactly a single
    ``pending`` command that starts at 0."""
    if delay <= 0:
        return command
    slot = sample % delay
    applied = history[slot]
    history[slot] = command
    return applied


class DelayLine:
    """:func:`delayed_command` for a stand stepped from Python, ``width`` commands a sample
    (a joint's two muscles): ``push(commands)`` returns the commands to apply now."""

    def __init__(self, delay: int, width: int = 1) -> None:
        self.delay = int(delay)
        self.width = int(width)
        self.reset()

    def reset(self) -> None:
        self.history = [(0.0,) * self.width] * max(self.delay, 1)
        self.sample = 0

    def push(self, commands: tuple) -> tuple:
        sample, self.sample = self.sample, self.sample + 1
        if self.delay <= 0:
            return commands
        slot = sample % self.delay
        applied, self.history[slot] = self.history[slot], commands
        return applied


def sensor_noise(samples: int, seed: int) -> np.ndarray:
    """Standard-normal noise, ``(samples, 3)`` for position, pressure and force, from one
    seeded generator (scaled by each sensor's standard deviation in the loop)."""
    return np.random.default_rng(seed).standard_normal((samples, NOISE_CHANNELS))


def noise_for(sensors: SensorSettings, samples: int, seed: int) -> np.ndarray:
    """:func:`sensor_noise` for a run, or zeros when no sensor is noisy (the draw is then
    skipped: it costs about a millisecond per 20,000 samples). All three channels are drawn
    whenever one is noisy, so a channel's noise does not depend on the others' settings."""
    if not sensors.noisy:
        return np.zeros((samples, NOISE_CHANNELS))
    return sensor_noise(samples, seed)


@njit
def quantize(value: float, resolution: float) -> float:
    """``value`` rounded to the nearest multiple of ``resolution`` (0: unchanged)."""
    if resolution <= 0.0:
        return value
    return resolution * math.floor(value / resolution + 0.5)


@njit
def measure(value: float, resolution: float, noise_scale: float, unit_noise: float) -> float:
    """A sensor reading: the true ``value`` plus scaled noise, then quantized."""
    return quantize(value + noise_scale * unit_noise, resolution)


# ---- the command path ----------------------------------------------------------------------------
@njit
def dead_band(command: float, half_width: float, limit: float) -> float:
    """The opening a valve with a dead band passes for ``command`` [V]: 0 within
    ``+-half_width`` [V], then rising linearly to ``+-limit`` [V] at ``+-limit``
    (``(|u| - d) u_max / (u_max - d)``, continuous, full scale kept); 0 width: ``command``."""
    if half_width <= 0.0:
        return command
    magnitude = abs(command)
    if magnitude <= half_width:
        return 0.0
    return math.copysign((magnitude - half_width) * limit / (limit - half_width), command)


@njit
def play(command: float, output: float, width: float) -> float:
    """The valve's hysteresis as a play operator: the spool's command after ``command`` [V]
    when it was at ``output`` [V]; it follows ``command`` at ``width / 2`` [V] behind it and
    holds while ``command`` turns within the loop of ``width`` (0: ``command``)."""
    if width <= 0.0:
        return command
    half = 0.5 * width
    if command > output + half:
        return command - half
    if command < output - half:
        return command + half
    return output


def jitter_steps(sensors: SensorSettings, samples: int, dt: float, steps: int, seed: int) -> np.ndarray:
    """Integrator steps by which each sample's command update comes late: uniform over
    ``0 .. timing_jitter / dt`` (rounded, at most ``steps - 1``), drawn from the run's seed
    on a stream of its own (the sensor noise is the same with or without jitter); zeros
    without jitter."""
    count = np.zeros(samples, dtype=np.int64)
    if sensors.timing_jitter <= 0.0:
        return count
    largest = min(int(round(sensors.timing_jitter / dt)), steps - 1)
    if largest <= 0:
        return count
    generator = np.random.default_rng(np.random.SeedSequence([int(seed), 0x7A11]))
    return generator.integers(0, largest + 1, samples).astype(np.int64)
