"""Faults injected into a closed-loop run, and the safe range a run is judged against.

A :class:`Fault` is one failure of the stand for a window of time: a sensor that drops out,
sticks, gets noisy or loses encoder counts; a valve that sticks or slows down; the supply
pressure falling; a load added to the muscle. :func:`famsim.closed_loop.simulate_closed_loop`
takes a sequence of them (``faults=``) and runs them inside its compiled loop, as data.

When a fault acts
    Every fault switches at sample boundaries: it acts at the samples ``k`` whose time
    ``t_k = k T`` lies in ``start <= t_k < start + duration`` (``T`` the controller's sample
    period; a window edge within 1e-9 of a sample period of a sample counts as on it). A
    sensor fault changes the readings of those samples; a valve or plant fault acts over the
    whole sample period ``[t_k, t_k + T)`` that follows each of them. A window that holds no
    sample (shorter than ``T`` and between two samples, or after the run) has no effect.

What each kind does (:data:`FAULT_KINDS`)
    Sensor faults act on the reading the controller gets, after the sensor's quantization
    and noise, and before the controller (the one sample of computational delay is
    unchanged); the record's ``MEASURED_*`` columns show the faulted readings. Several
    sensor faults on one sensor apply in the order given. The controller's estimator starts
    from the unfaulted readings of sample 0 (the stand was healthy before the run).
    Valve faults act on the valve's first-order lag: a stuck valve holds the command it had
    reached when the fault started (also with ``valve_bandwidth = 0``, where it otherwise
    follows the command at once); a slow valve lags with the fault's corner frequency; a
    stuck valve wins over a slow one, and of two slow ones the slower. The record's
    ``COMMAND`` column stays the controller's command. Plant faults change the simulated
    plant only, never the controller's model (the controller does not know): a supply drop
    scales the plant's supply pressure (overlapping drops: the lowest fraction), a load step
    adds tension through the plant's scripted disturbance, so the load cell reads it as it
    would a real load and the muscle feels it (overlapping steps add). The plant reads its
    supply pressure only in the valve's flow, so a drop acts as each valve model has it: the
    orifice and servo valves flow back into a supply below the chamber, while the seed's
    linear valve (its reconstructed limits) only stops filling there, so a chamber above the
    dropped supply keeps its pressure until the controller vents it.

The safe range (:class:`SafeRange`, :func:`first_excursion`) says whether a run stayed
within its stroke and pressure limits, and if not, when it first left them and why.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from famsim._jit import njit
from famsim.config import ConfigError, _suggest, to_si
from famsim.params import PlantParameters, StiffnessModel

if TYPE_CHECKING:
    from famsim.closed_loop import ClosedLoopResult

FAULT_KINDS: dict[str, str] = {
    "sensor-dropout": "the sensor reads `magnitude` instead of the plant (default 0) [m, Pa or N, the sensor's unit]",
    "stuck-sensor": "the sensor holds the reading of the sample before the fault; no magnitude",
    "noise-burst": "white noise of standard deviation `magnitude` [m, Pa or N, the sensor's unit] added to the "
    "reading",
    "encoder-glitch": "the position reading is offset by `magnitude` [m] (lost or extra encoder counts)",
    "stuck-valve": "the valve stays where it was when the fault started; no magnitude",
    "slow-valve": "the valve lags as a first order with corner frequency `magnitude` [Hz]",
    "supply-drop": "the supply pressure falls to `magnitude` [-] of nominal, a fraction in [0, 1)",
    "load-step": "tension `magnitude` [N] is added to the load (positive stretches the muscle)",
}
"""Every fault kind, with what it does and what its ``magnitude`` means, in SI."""

SENSORS: tuple[str, ...] = ("position", "pressure", "force")
"""The readings a sensor fault can act on: encoder or potentiometer [m], pressure transducer
[Pa] gauge, load cell [N] tension."""

SENSOR_UNITS: dict[str, str] = {"position": "m", "pressure": "Pa", "force": "N"}

SENSOR_KINDS = ("sensor-dropout", "stuck-sensor", "noise-burst", "encoder-glitch")
VALVE_KINDS = ("stuck-valve", "slow-valve")
PLANT_KINDS = ("supply-drop", "load-step")
_MAGNITUDE_UNITS = {"encoder-glitch": "m", "slow-valve": "Hz", "supply-drop": "", "load-step": "N"}
_MAGNITUDE_EXAMPLES = {
    "position": '"0.5 mm"',
    "pressure": '"20 kPa"',
    "force": '"2 N"',
    "encoder-glitch": '"0.5 mm"',
    "slow-valve": '"10 Hz"',
    "supply-drop": "0.5",
    "load-step": '"20 N"',
}

# ---- the fault table the compiled loop reads: one row per fault -------------------------------
KIND, SENSOR, START_SAMPLE, END_SAMPLE, MAGNITUDE, AUXILIARY = range(6)
FAULT_COLUMNS = 6
# AUXILIARY: the noise column of a burst; the valve's decay per integrator step of a slow valve
KIND_CODES: dict[str, int] = {kind: code for code, kind in enumerate(FAULT_KINDS)}
SENSOR_DROPOUT, STUCK_SENSOR, NOISE_BURST, ENCODER_GLITCH, STUCK_VALVE, SLOW_VALVE, SUPPLY_DROP, LOAD_STEP = (
    range(8)
)
# the compiled code tells sensor kinds by code <= ENCODER_GLITCH: keep the kinds in this order
assert [KIND_CODES[kind] for kind in SENSOR_KINDS + VALVE_KINDS + PLANT_KINDS] == list(range(8))
SENSOR_CODES: dict[str, int] = {sensor: code for code, sensor in enumerate(SENSORS)}
_EDGE_TOLERANCE = 1e-9  # [sample periods] a window edge this close to a sample is on it


class FaultFieldError(ValueError):
    """A field of a :class:`Fault` that is wrong; ``field`` names it."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(message)
        self.field = field


def _real(field: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise FaultFieldError(field, f"fault {field} must be a number in SI units (got {value!r})")
    return float(value)


@dataclass(frozen=True)
class Fault:
    """One fault of a run, in SI units (see the module's text for when and how it acts).

    Parameters
    ----------
    kind : one of :data:`FAULT_KINDS`
    start : [s] the first sample time the fault may act at (``t >= start``)
    duration : [s] it acts while ``start <= t < start + duration``; ``inf``: to the end
    sensor : the reading a sensor fault acts on, one of :data:`SENSORS` (``encoder-glitch``:
        position only); not used by the valve and plant kinds
    magnitude : by kind: ``noise-burst`` the noise's standard deviation [m, Pa or N of the
        sensor]; ``encoder-glitch`` the offset added to the position reading [m];
        ``slow-valve`` the valve's corner frequency while the fault lasts [Hz];
        ``supply-drop`` the supply pressure while it lasts, as a fraction of nominal [-] in
        [0, 1); ``load-step`` the tension added [N] (positive stretches the muscle);
        ``sensor-dropout`` the value read while it lasts [m, Pa or N] (NaN: 0);
        ``stuck-sensor``, ``stuck-valve``: none (leave NaN)
    """

    kind: str
    start: float
    duration: float = math.inf
    sensor: str = "position"
    magnitude: float = math.nan

    def __post_init__(self) -> None:
        if not isinstance(self.kind, str) or self.kind not in FAULT_KINDS:
            hint = _suggest(self.kind, list(FAULT_KINDS)) if isinstance(self.kind, str) else ""
            raise FaultFieldError(
                "kind", f"fault kind {self.kind!r} is unknown; {hint}choose one of {', '.join(FAULT_KINDS)}"
            )
        start, duration, magnitude = (
            _real("start", self.start),
            _real("duration", self.duration),
            _real("magnitude", self.magnitude),
        )
        if not (math.isfinite(start) and start >= 0.0):
            raise FaultFieldError(
                "start",
                f"fault start must be a finite time of at least 0 s (got {start!r} s); "
                "give the time into the run the fault begins, e.g. 8.0",
            )
        if not duration > 0.0:  # NaN fails too
            raise FaultFieldError(
                "duration",
                f"fault duration must be positive (got {duration!r} s); give how long "
                "it lasts, e.g. 0.2, or inf for the rest of the run",
            )
        if self.sensor not in SENSORS:
            hint = _suggest(self.sensor, list(SENSORS)) if isinstance(self.sensor, str) else ""
            raise FaultFieldError(
                "sensor", f"fault sensor {self.sensor!r} is unknown; {hint}choose one of {', '.join(SENSORS)}"
            )
        if self.kind == "encoder-glitch" and self.sensor != "position":
            raise FaultFieldError(
                "sensor",
                f"an encoder glitch acts on the position reading, not on {self.sensor!r}; "
                "leave sensor at 'position', or use a sensor-dropout or noise-burst",
            )
        magnitude = self._checked_magnitude(magnitude)
        object.__setattr__(self, "start", start)
        object.__setattr__(self, "duration", duration)
        object.__setattr__(self, "magnitude", magnitude)

    def _checked_magnitude(self, magnitude: float) -> float:
        kind, unit = self.kind, self.unit
        if kind in ("stuck-sensor", "stuck-valve"):
            if not math.isnan(magnitude):
                raise FaultFieldError(
                    "magnitude", f"a {kind} fault takes no magnitude (got {magnitude!r}); leave it out"
                )
            return magnitude
        if kind == "sensor-dropout":
            if math.isnan(magnitude):
                return 0.0
            if not math.isfinite(magnitude):
                raise FaultFieldError(
                    "magnitude",
                    f"a sensor-dropout reads a finite value (got {magnitude!r} {unit}); "
                    "give the value the sensor reads while it is out, or leave it out for 0",
                )
            return magnitude
        if math.isnan(magnitude):
            raise FaultFieldError("magnitude", f"a {kind} fault needs a magnitude: {FAULT_KINDS[kind]}")
        if kind == "noise-burst" and not (math.isfinite(magnitude) and magnitude > 0.0):
            raise FaultFieldError(
                "magnitude",
                f"a noise-burst's magnitude is a standard deviation and must be positive "
                f"and finite (got {magnitude!r} {unit}); e.g. "
                f"{_MAGNITUDE_EXAMPLES[self.sensor]}",
            )
        if kind == "slow-valve" and not (math.isfinite(magnitude) and magnitude > 0.0):
            raise FaultFieldError(
                "magnitude",
                f"a slow-valve's magnitude is the valve's corner frequency and must be "
                f"positive and finite (got {magnitude!r} Hz); a valve of 0 Hz is a "
                "stuck-valve",
            )
        if kind == "supply-drop" and not 0.0 <= magnitude < 1.0:
            raise FaultFieldError(
                "magnitude",
                f"a supply-drop's magnitude is the supply pressure left as a fraction of "
                f"nominal, in [0, 1) (got {magnitude!r}); e.g. 0.5 for half the supply",
            )
        if kind in ("encoder-glitch", "load-step") and not (math.isfinite(magnitude) and magnitude != 0.0):
            raise FaultFieldError(
                "magnitude",
                f"a {kind}'s magnitude must be finite and not zero (got {magnitude!r} "
                f"{unit}); e.g. {_MAGNITUDE_EXAMPLES[kind]}",
            )
        return magnitude

    @property
    def unit(self) -> str:
        """The SI unit of ``magnitude`` ("" dimensionless, "-" none)."""
        if self.kind in ("stuck-sensor", "stuck-valve"):
            return "-"
        if self.kind in ("sensor-dropout", "noise-burst"):
            return SENSOR_UNITS[self.sensor]
        return _MAGNITUDE_UNITS[self.kind]

    @property
    def end(self) -> float:
        """[s] the first time the fault no longer acts (``inf``: it lasts to the end)."""
        return self.start + self.duration

    def to_dict(self) -> dict:
        """JSON-able: SI numbers; ``duration`` inf and an unused ``magnitude`` are None, and so
        is ``sensor`` for the valve and plant kinds."""
        return {
            "kind": self.kind,
            "start": self.start,
            "duration": None if math.isinf(self.duration) else self.duration,
            "sensor": self.sensor if self.kind in SENSOR_KINDS else None,
            "magnitude": None if math.isnan(self.magnitude) else self.magnitude,
        }

    def describe(self) -> str:
        """One line for a report, e.g. ``position sensor drops out from 8 s for 0.2 s``."""
        window = f"from {self.start:g} s" + (
            " on" if math.isinf(self.duration) else f" for {self.duration:g} s"
        )
        value = f"{self.magnitude:g} {self.unit}"
        sensor = f"{self.sensor} sensor"
        what = {
            "sensor-dropout": f"{sensor} drops out" + (f" (reads {value})" if self.magnitude != 0.0 else ""),
            "stuck-sensor": f"{sensor} sticks",
            "noise-burst": f"{sensor} noise burst of {value} (standard deviation)",
            "encoder-glitch": f"encoder glitch: position reading off by {value}",
            "stuck-valve": "valve sticks",
            "slow-valve": f"valve slows to {value}",
            "supply-drop": f"supply pressure drops to {self.magnitude * 100:g} % of nominal",
            "load-step": f"load steps by {value} of tension",
        }[self.kind]
        return f"{what} {window}"


_TABLE_KEYS = ("kind", "sensor", "start", "duration", "magnitude")


def fault_from_table(table: dict, where: str) -> Fault:
    """A :class:`Fault` from one TOML table with unit strings, e.g.
    ``{kind = "noise-burst", sensor = "pressure", start = "8 s", duration = "0.5 s",
    magnitude = "20 kPa"}``.

    ``kind`` and ``start`` are required; ``duration`` left out lasts to the end of the run,
    ``sensor`` (sensor kinds only) left out is ``position``. ``magnitude`` is in the sensor's unit for
    ``noise-burst`` and ``sensor-dropout``, a length for ``encoder-glitch``, a frequency for
    ``slow-valve``, a plain number (or percentage) for ``supply-drop``, a force for
    ``load-step``; the stuck kinds take none. Every problem raises
    :class:`famsim.config.ConfigError` naming ``where.key``, the value and the fix.
    """
    if not isinstance(table, dict):
        raise ConfigError(
            f'`{where}` must be a table such as {{ kind = "stuck-sensor", sensor = "position", '
            f'start = "8 s", duration = "0.2 s" }} (got {table!r})'
        )
    for key in table:
        if key not in _TABLE_KEYS:
            raise ConfigError(
                f"`{where}.{key}` is not a fault field; {_suggest(str(key), list(_TABLE_KEYS))}"
                f"a fault has {', '.join(_TABLE_KEYS)}"
            )
    kind = table.get("kind")
    if kind is None:
        raise ConfigError(f"`{where}` needs `kind`, one of {', '.join(FAULT_KINDS)}")
    if not isinstance(kind, str) or kind not in FAULT_KINDS:
        hint = _suggest(kind, list(FAULT_KINDS)) if isinstance(kind, str) else ""
        raise ConfigError(
            f"`{where}.kind`: {kind!r} is not a fault kind; {hint}choose one of {', '.join(FAULT_KINDS)}"
        )
    sensor = table.get("sensor", "position")
    if not isinstance(sensor, str) or sensor not in SENSORS:
        hint = _suggest(sensor, list(SENSORS)) if isinstance(sensor, str) else ""
        raise ConfigError(
            f"`{where}.sensor`: {sensor!r} is not a sensor; {hint}choose one of {', '.join(SENSORS)}"
        )
    if "sensor" in table and kind not in SENSOR_KINDS:
        raise ConfigError(f"`{where}.sensor`: a {kind} fault acts on no sensor (got {sensor!r}); remove it")
    if "start" not in table:
        raise ConfigError(f'`{where}` needs `start`, the time into the run the fault begins, e.g. "8 s"')
    start = to_si(table["start"], "s", f"{where}.start", '"8 s"')
    duration = (
        to_si(table["duration"], "s", f"{where}.duration", '"0.2 s"') if "duration" in table else math.inf
    )
    magnitude = math.nan
    if "magnitude" in table:
        if kind in ("stuck-sensor", "stuck-valve"):
            raise ConfigError(
                f"`{where}.magnitude`: a {kind} fault takes no magnitude (got {table['magnitude']!r}); "
                "remove it"
            )
        unit = SENSOR_UNITS[sensor] if kind in ("sensor-dropout", "noise-burst") else _MAGNITUDE_UNITS[kind]
        example = _MAGNITUDE_EXAMPLES[sensor if kind in ("sensor-dropout", "noise-burst") else kind]
        magnitude = to_si(table["magnitude"], unit, f"{where}.magnitude", example)
    try:
        return Fault(kind, start, duration, sensor, magnitude)
    except FaultFieldError as error:
        given = f" (given as {table[error.field]!r})" if error.field in table else ""
        raise ConfigError(f"`{where}.{error.field}`{given}: {error}") from None


# ---- encoding for the compiled loop ------------------------------------------------------------------
@dataclass(frozen=True)
class EncodedFaults:
    """The faults of one run as the compiled loop takes them.

    ``table`` (faults, :data:`FAULT_COLUMNS`): kind and sensor codes, the first sample a
    fault acts at and the first it no longer does, its magnitude and an auxiliary number;
    ``burst_noise`` (samples + 1, bursts): standard-normal draws for the noise bursts;
    ``plant_variants``: the healthy plant's compiled parameters first, then the plant's
    under each combination of plant faults that occurs; the run goes in
    phases of constant plant, phase ``i`` from sample ``phase_starts[i]`` on
    ``plant_variants[phase_variants[i]]``.
    """

    table: np.ndarray
    burst_noise: np.ndarray
    plant_variants: tuple
    phase_starts: np.ndarray
    phase_variants: np.ndarray


def no_faults(plant: PlantParameters) -> EncodedFaults:
    """The encoding of a run without faults: one phase on the healthy plant."""
    return EncodedFaults(
        np.zeros((0, FAULT_COLUMNS)),
        np.zeros((0, 0)),
        (plant.compiled(),),
        np.zeros(1, dtype=np.int64),
        np.zeros(1, dtype=np.int64),
    )


def first_sample_from(time: float, sample_period: float, samples: int) -> int:
    """The first sample index ``k`` with ``k T >= time`` (to within 1e-9 of ``T``), at most
    ``samples + 1`` (after the run)."""
    if not math.isfinite(time):
        return samples + 1
    return int(min(samples + 1, max(0, math.ceil(time / sample_period - _EDGE_TOLERANCE))))


def encode_faults(
    faults: Sequence[Fault],
    plant: PlantParameters,
    *,
    sample_period: float,
    samples: int,
    dt: float,
    seed: int,
) -> EncodedFaults:
    """:class:`EncodedFaults` for ``faults`` on ``plant`` (its valve's own bandwidth
    included), a run of ``samples`` sample periods of ``sample_period`` [s], integrator
    step ``dt`` [s] and noise ``seed``.

    Noise bursts draw from their own stream, ``numpy.random.default_rng([seed, 1])``, one
    column per burst for every sample, and only when there is a burst: the sensors' own
    noise (``default_rng(seed)``) is the same with and without faults.
    """
    faults = tuple(faults)
    valve_bandwidth = plant.valve.bandwidth
    if not faults:
        return no_faults(plant)
    for index, fault in enumerate(faults):
        if not isinstance(fault, Fault):
            raise TypeError(
                f"faults[{index}] is {fault!r}, not a famsim.faults.Fault; build it with "
                "Fault(kind, start, ...) or fault_from_table"
            )
        if fault.kind == "slow-valve" and valve_bandwidth > 0.0 and fault.magnitude >= valve_bandwidth:
            raise ValueError(
                f"faults[{index}] ({fault.describe()}) is not slower than the valve's own "
                f"{valve_bandwidth:g} Hz; give a corner frequency below it"
            )
    table = np.zeros((len(faults), FAULT_COLUMNS))
    bursts = 0
    for row, fault in zip(table, faults):
        row[KIND] = KIND_CODES[fault.kind]
        row[SENSOR] = SENSOR_CODES[fault.sensor]
        row[START_SAMPLE] = first_sample_from(fault.start, sample_period, samples)
        row[END_SAMPLE] = first_sample_from(fault.end, sample_period, samples)
        row[MAGNITUDE] = fault.magnitude
        if fault.kind == "noise-burst":
            row[AUXILIARY] = bursts
            bursts += 1
        elif fault.kind == "slow-valve":
            row[AUXILIARY] = 2.0 * math.pi * fault.magnitude  # the lag's rate [1/s]
    burst_noise = (
        np.random.default_rng([seed, 1]).standard_normal((samples + 1, bursts))
        if bursts
        else np.zeros((0, 0))
    )
    variants, starts, phase_variants = _plant_phases(faults, table, plant, samples)
    return EncodedFaults(table, burst_noise, variants, starts, phase_variants)


def _plant_phases(faults: tuple[Fault, ...], table: np.ndarray, plant: PlantParameters, samples: int):
    """``(variants, phase starts, phase variants)``: the plant under each combination of
    plant faults that occurs (the healthy plant first), and the phases of constant plant."""
    plant_rows = [index for index, fault in enumerate(faults) if fault.kind in PLANT_KINDS]
    windows = [(int(table[index, START_SAMPLE]), int(table[index, END_SAMPLE])) for index in plant_rows]
    edges = sorted({0} | {edge for window in windows for edge in window if edge <= samples})
    combinations: list[tuple[int, ...]] = [()]  # the healthy plant: no plant fault acts
    starts: list[int] = []
    phase_variants: list[int] = []
    for edge in edges:
        active = tuple(index for index, (first, end) in zip(plant_rows, windows) if first <= edge < end)
        if active not in combinations:
            combinations.append(active)
        variant = combinations.index(active)
        if not phase_variants or phase_variants[-1] != variant:
            starts.append(edge)
            phase_variants.append(variant)
    variants = tuple(
        _faulted_plant(plant, [faults[index] for index in active]).compiled() for active in combinations
    )
    return variants, np.array(starts, dtype=np.int64), np.array(phase_variants, dtype=np.int64)


def _faulted_plant(plant: PlantParameters, active: list[Fault]) -> PlantParameters:
    """The plant with ``active`` plant faults acting: the supply pressure at the lowest
    active fraction, every point of the scripted tension raised by the sum of the active
    load steps (a constant added to the interpolated tension; a plant without a script gets
    a one-point script, which holds its value at every time)."""
    drops = [fault.magnitude for fault in active if fault.kind == "supply-drop"]
    if drops:
        plant = plant.replace(
            fluid=dataclasses.replace(plant.fluid, supply_pressure=plant.fluid.supply_pressure * min(drops))
        )
    steps = [fault.magnitude for fault in active if fault.kind == "load-step"]
    if steps:
        added = math.fsum(steps)
        load = plant.load
        if not load.disturbance_times:
            load = dataclasses.replace(load, disturbance_times=(0.0,), disturbance_tensions=(added,))
        else:
            load = dataclasses.replace(
                load, disturbance_tensions=tuple(t + added for t in load.disturbance_tensions)
            )
        plant = plant.replace(load=load)
    return plant


# ---- what the compiled loop does with the table ---------------------------------------------------------
@njit
def apply_sensor_faults(
    faults: np.ndarray,
    sample: int,
    burst_noise: np.ndarray,
    held: np.ndarray,
    readings: np.ndarray,
    previous: np.ndarray,
) -> None:
    """Turn the healthy ``readings`` of ``sample`` (position [m], pressure [Pa], tension [N],
    in place) into the faulted ones, in the order of the table. ``previous`` holds the
    readings the controller got at the sample before (updated here); ``held`` the value each
    stuck sensor holds (set at its first sample)."""
    for index in range(faults.shape[0]):
        kind = int(faults[index, KIND])
        if kind > ENCODER_GLITCH or not (faults[index, START_SAMPLE] <= sample < faults[index, END_SAMPLE]):
            continue
        channel = int(faults[index, SENSOR])
        if kind == SENSOR_DROPOUT:
            readings[channel] = faults[index, MAGNITUDE]
        elif kind == STUCK_SENSOR:
            if sample == faults[index, START_SAMPLE]:
                held[index] = previous[channel]
            readings[channel] = held[index]
        elif kind == NOISE_BURST:
            readings[channel] += faults[index, MAGNITUDE] * burst_noise[sample, int(faults[index, AUXILIARY])]
        else:  # encoder glitch
            readings[channel] += faults[index, MAGNITUDE]
    for channel in range(readings.shape[0]):
        previous[channel] = readings[channel]


@njit
def valve_faults_at(faults: np.ndarray, sample: int, lag_rate: float):
    """``(lag rate [1/s], stuck)`` over the sample period after ``sample``: the valve's lag
    rate (the slowest of its own, 0 meaning none, and the active slow-valve faults') and
    whether a stuck-valve fault holds it."""
    rate = lag_rate
    stuck = False
    for index in range(faults.shape[0]):
        kind = int(faults[index, KIND])
        if kind != STUCK_VALVE and kind != SLOW_VALVE:
            continue
        if not (faults[index, START_SAMPLE] <= sample < faults[index, END_SAMPLE]):
            continue
        if kind == STUCK_VALVE:
            stuck = True
        elif rate <= 0.0:
            rate = faults[index, AUXILIARY]
        else:
            rate = min(rate, faults[index, AUXILIARY])
    return rate, stuck


# ---- the safe range ------------------------------------------------------------------------------
HARD_STOP_TOLERANCE = 1e-6  # [m] below the hard stop at x = 0, which holds x >= 0 exactly: rounding only
EXTENSION_ALLOWANCE = 0.05  # [-] of L0, how far a piecewise tube (no hard stop) may extend
PRESSURE_TOLERANCE = 0.05  # [-] of the supply pressure


@dataclass(frozen=True)
class SafeRange:
    """The stroke and pressure limits a run must stay within.

    ``min_contraction`` and ``max_contraction`` [m] bound the true contraction,
    ``max_pressure`` [Pa] gauge the true pressure.
    """

    min_contraction: float
    max_contraction: float
    max_pressure: float

    def __post_init__(self) -> None:
        for name in ("min_contraction", "max_contraction", "max_pressure"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"safe range {name} must be finite (got {getattr(self, name)!r})")
        if not self.min_contraction < self.max_contraction:
            raise ValueError(
                f"safe range min_contraction ({self.min_contraction:g} m) must be below max_contraction "
                f"({self.max_contraction:g} m)"
            )
        if not self.max_pressure > 0.0:
            raise ValueError(f"safe range max_pressure must be positive (got {self.max_pressure:g} Pa gauge)")

    @classmethod
    def for_plant(cls, plant: PlantParameters) -> SafeRange:
        """Defaults from the plant alone [chosen: the seed names no stand limits]:

        - ``min_contraction``: the hard stop at 0 less 1 um (:data:`HARD_STOP_TOLERANCE`;
          the stop holds ``x >= 0`` exactly, so only rounding could use it); a piecewise tube
          has no stop and may extend to 5 % of ``L0`` (:data:`EXTENSION_ALLOWANCE`), beyond
          which its linear extension law is no description of a real tube.
        - ``max_contraction``: the braid's geometric limit ``L0 - b0/sqrt(3)`` (the braid
          at 54.7 deg; the muscle can pull no further). A stretching braid reaches its limit a
          little earlier; the runner stops such a run, which :func:`first_excursion` reports.
          A stand's own end stops are tighter: give them instead.
        - ``max_pressure``: the supply pressure plus 5 % (:data:`PRESSURE_TOLERANCE`). No
          valve fills above its supply, so only compression can get there: the load
          stretching a muscle whose valve is closed or stuck, which is what the limit is for;
          5 % keeps the valves' approach to the supply clear of it.
        """
        relaxed_length = plant.geometry.relaxed_length
        if plant.tube.model == StiffnessModel.PIECEWISE:
            lowest = -EXTENSION_ALLOWANCE * relaxed_length
        else:
            lowest = -HARD_STOP_TOLERANCE
        return cls(
            lowest, plant.geometry.contraction_limit, plant.fluid.supply_pressure * (1.0 + PRESSURE_TOLERANCE)
        )

    def to_dict(self) -> dict:
        return {
            "min_contraction": self.min_contraction,
            "max_contraction": self.max_contraction,
            "max_pressure": self.max_pressure,
        }


@dataclass(frozen=True)
class Excursion:
    """The first time a run left its safe range: ``time`` [s], ``reason`` (a sentence with
    the value and the limit, or the runner's failure message) and ``quantity``
    (``"contraction"``, ``"pressure"`` or ``"runner"``)."""

    time: float
    reason: str
    quantity: str

    def to_dict(self) -> dict:
        return {"time": self.time, "reason": self.reason, "quantity": self.quantity}


def _pressure_text(pressure: float) -> str:
    return f"{pressure / 1e6:.4g} MPa" if abs(pressure) >= 1e6 else f"{pressure / 1e3:.4g} kPa"


def first_excursion(result: ClosedLoopResult, safe: SafeRange) -> Excursion | None:
    """The first sample of ``result`` whose true contraction or pressure is outside ``safe``
    (a non-finite value counts as outside), or None if there is none.

    A run that failed (``result.status`` not SUCCESS) is an excursion at its failure time
    with the runner's message, unless a recorded sample (all of them come before the
    failure) already left the range.
    """
    from famsim.closed_loop import CONTRACTION, PRESSURE, TIME
    from famsim.simulate import Status

    record = result.record
    contraction, pressure = record[:, CONTRACTION], record[:, PRESSURE]
    inside = (
        (contraction >= safe.min_contraction)
        & (contraction <= safe.max_contraction)
        & (pressure <= safe.max_pressure)
    )
    if not inside.all():
        index = int(np.argmin(inside))
        time, x, p = float(record[index, TIME]), float(contraction[index]), float(pressure[index])
        if not math.isfinite(x):
            return Excursion(time, f"contraction {x!r} is not finite", "contraction")
        if x > safe.max_contraction:
            return Excursion(
                time,
                f"contraction {x * 1e3:.4g} mm above the stroke limit {safe.max_contraction * 1e3:.4g} mm",
                "contraction",
            )
        if x < safe.min_contraction:
            return Excursion(
                time,
                f"contraction {x * 1e3:.4g} mm below the stroke limit {safe.min_contraction * 1e3:.4g} mm",
                "contraction",
            )
        if not math.isfinite(p):
            return Excursion(time, f"pressure {p!r} is not finite", "pressure")
        return Excursion(
            time,
            f"pressure {_pressure_text(p)} above the limit {_pressure_text(safe.max_pressure)}",
            "pressure",
        )
    if result.status != Status.SUCCESS:
        return Excursion(float(result.failure_time), result.message, "runner")
    return None
