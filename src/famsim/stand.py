"""The Stand: what a controller talks to, simulated or real.

A stand is sampled: ``reset(seed)`` puts it at rest and returns the first
:class:`Measurement`; ``step(command)`` holds ``command`` [V] for one sample period and
returns the next measurement; ``close()`` releases it. A controller's loop is then the same
whether the stand is famsim's simulation (:class:`SimulatedStand`), a hardware-in-the-loop
simulator or a real test stand over the network:

    measurement = stand.reset(seed)
    state = controller.init(measurement)
    for k in range(samples):
        command = controller.step_in_place(state, k * T, measurement, reference_at(k * T))
        measurement = stand.step(command)

The fused compiled loop of :func:`famsim.closed_loop.simulate_closed_loop` is the fast path
for a controller on a simulated stand; it gives the same numbers as driving the
:class:`SimulatedStand` sample by sample (tests/test_stand.py holds them equal).

What the stand owns: the rig's state and its integration (fixed steps, the hard stop), the
valve's lag, the sensors (resolution, noise, the computational delay of the command) and
faults. What it does not: the estimator and the law, which are the controller's.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np

from famsim import plant as plant_model
from famsim.integrate import method as integration_method
from famsim.params import PlantParameters
from famsim.rigs import slider
from famsim.signal import (
    DelayLine,
    SensorSettings,
    dead_band,
    jitter_steps,
    measure,
    noise_for,
    play,
    quantize,
)


class Measurement(NamedTuple):
    """What a slider stand's sensors read at one sample: ``position`` [m] (contraction),
    ``pressure`` [Pa] gauge, ``tension`` [N] at the load cell, at ``time`` [s] of the
    stand's clock; ``status`` 0 while the stand runs, else the code of what stopped it
    (:class:`famsim.simulate.Status`)."""

    position: float
    pressure: float = 0.0
    tension: float = 0.0
    time: float = 0.0
    status: int = 0


class Stand(Protocol):
    """The protocol every stand follows."""

    sample_period: float

    def reset(self, seed: int = 0) -> Measurement:
        """Start a run at rest; the first measurement."""
        ...

    def step(self, command: float) -> Measurement:
        """Hold ``command`` [V] for one sample period; the measurement after it."""
        ...

    def close(self) -> None:
        """Release the stand (vent, close sockets)."""
        ...


class StandStopped(RuntimeError):
    """The stand stopped (the rig left its range); ``measurement.status`` says why."""


class SimulatedStand:
    """famsim's simulated slider stand: the rig, its sensors and faults, sampled.

    Parameters
    ----------
    plant : the slider's parameters (its valve's ``bandwidth`` is the lag)
    sensors : resolution, noise and the command's delay (:class:`famsim.signal.SensorSettings`)
    sample_period : [s] the controller's; a whole multiple of ``dt``
    dt : integrator step [s]
    duration : [s] the longest run the stand is set up for (noise and faults are prepared
        for it); :meth:`step` past it raises
    method : fixed-step integrator (:data:`famsim.integrate.METHODS`)
    faults : :class:`famsim.faults.Fault` s, switching at sample boundaries
    initial_position : [m] where the stand rests at :meth:`reset` (default the hard stop),
        holding its load with the pressure that balances it
    """

    def __init__(
        self,
        plant: PlantParameters,
        sensors: SensorSettings,
        *,
        sample_period: float,
        dt: float,
        duration: float,
        method: str = "rk4",
        faults: Sequence = (),
        initial_position: float = 0.0,
    ) -> None:
        from famsim.simulate import steps_per_sample

        self.plant = plant
        self.sensors = sensors
        self.sample_period = float(sample_period)
        self.dt = float(dt)
        self.steps = steps_per_sample(self.sample_period, self.dt, "controller sample period")
        self.samples = steps_per_sample(duration, self.sample_period, "stand duration")
        self.tableau = integration_method(method).padded()
        self.faults = tuple(faults)
        self.initial_position = float(initial_position)
        self._sensor_vector = sensors.to_vector()
        self._rates = slider.stage_rates()
        self._no_record = np.empty((0, slider.STATE_COUNT))
        self.state = np.full(slider.STATE_COUNT, np.nan)
        self.sample = -1

    def reset(self, seed: int = 0) -> Measurement:
        from famsim.closed_loop import resting_state
        from famsim.faults import encode_faults, no_faults

        self.seed = int(seed)
        self.noise = noise_for(self.sensors, self.samples + 1, self.seed)
        self.jitter = jitter_steps(self.sensors, self.samples + 1, self.dt, self.steps, self.seed)
        self.spool = 0.0  # the valve hysteresis' output
        self.target = 0.0  # the valve's target over the sample before
        if self.faults:
            self.encoded = encode_faults(
                self.faults,
                self.plant,
                sample_period=self.sample_period,
                samples=self.samples,
                dt=self.dt,
                seed=self.seed,
            )
        else:
            self.encoded = no_faults(self.plant)
        self.healthy = self.encoded.plant_variants[0]
        self.state = resting_state(self.healthy, self.initial_position)
        slider.enforce_stop(self.state, self.healthy)
        self.sample = 0
        self.delay = DelayLine(int(self.sensors.delay_samples))  # the command's latency, 0 V at the start
        self.applied = 0.0
        self.held = np.zeros(self.encoded.table.shape[0])
        self.readings = np.zeros(3)
        self.previous = np.zeros(3)
        self.previous[:] = self._read(0)  # before sample 0: what an estimator settles on
        return self._measurement()

    def _plant_now(self):  # noqa: ANN202 - a compiled plant
        phase = int(np.searchsorted(self.encoded.phase_starts, self.sample, side="right")) - 1
        return self.encoded.plant_variants[int(self.encoded.phase_variants[phase])]

    def _read(self, sample: int) -> tuple[float, float, float]:
        s = self._sensor_vector
        z = self.state
        tension = plant_model.interaction_force(
            sample * self.sample_period, z[slider.CONTRACTION], self._plant_now()
        )
        row = min(sample, self.noise.shape[0] - 1)
        return (
            measure(z[slider.CONTRACTION], s[0], s[1], self.noise[row, 0]),
            measure(z[slider.PRESSURE], s[2], s[3], self.noise[row, 1]),
            measure(tension, s[4], s[5], self.noise[row, 2]),
        )

    def _measurement(self, status: int = 0) -> Measurement:
        position, pressure, tension = self._read(self.sample)
        if self.encoded.table.shape[0] > 0:
            from famsim.faults import apply_sensor_faults

            self.readings[:] = (position, pressure, tension)
            apply_sensor_faults(
                self.encoded.table,
                self.sample,
                self.encoded.burst_noise,
                self.held,
                self.readings,
                self.previous,
            )
            position, pressure, tension = (float(v) for v in self.readings)
        return Measurement(position, pressure, tension, self.sample * self.sample_period, status)

    def step(self, command: float) -> Measurement:
        from famsim.faults import valve_faults_at

        if self.sample < 0:
            raise RuntimeError("reset the stand before stepping it")
        if self.sample >= self.samples:
            raise RuntimeError(
                f"the stand was set up for {self.samples} samples; make it with a longer duration"
            )
        command = float(command)
        if not math.isfinite(command):
            raise ValueError(f"the command must be finite (got {command!r} V)")
        if self.sensors.dac_resolution > 0.0:
            command = quantize(command, self.sensors.dac_resolution)
        (applied,) = self.delay.push((command,))
        self.applied = applied
        plant = self._plant_now()
        lag, stuck = plant.valve.lag_rate, False
        if self.encoded.table.shape[0] > 0:
            lag, stuck = valve_faults_at(self.encoded.table, self.sample, plant.valve.lag_rate)
        target = applied
        if self.sensors.shapes_command:
            limit = plant.valve.max_command
            self.spool = play(min(max(applied, -limit), limit), self.spool, self.sensors.valve_hysteresis)
            target = dead_band(self.spool, self.sensors.valve_dead_band, limit)
        if stuck:
            target = self.state[slider.VALVE]
        a, b, c, stages = self.tableau
        time = self.sample * self.sample_period
        late = int(self.jitter[self.sample])
        status = 0
        if late > 0:  # the update comes late: the sample's first steps hold the target before
            status, _ = slider.advance(
                time, self.target, lag, plant, self.dt, a, b, c, stages, late,
                self._rates, self.state, self._no_record, 0, 0,
            )  # fmt: skip
        if status == 0:
            status, _ = slider.advance(
                time + late * self.dt, target, lag, plant, self.dt, a, b, c, stages, self.steps - late,
                self._rates, self.state, self._no_record, 0, 0,
            )  # fmt: skip
        self.target = target
        self.sample += 1
        if status != 0:
            raise StandStopped(f"the simulated stand stopped at sample {self.sample}: status {status}")
        return self._measurement()

    def close(self) -> None:
        self.sample = -1


@dataclass(frozen=True)
class StandSettings:
    """A simulated stand, typed: the plant (its valve's lag in ``plant.valve.bandwidth``),
    its sensors, the controller's ``sample_period`` [s], the ``integrator_step`` [s] and
    ``method``, and the ``noise_seed`` of the sensors (an experiment file's ``[stand]`` and
    ``[sensors]``)."""

    plant: PlantParameters
    sensors: SensorSettings
    sample_period: float
    integrator_step: float
    method: str = "rk4"
    noise_seed: int = 0

    @property
    def valve_bandwidth(self) -> float:
        """[Hz] the stand's valve lag (``plant.valve.bandwidth``)."""
        return self.plant.valve.bandwidth


# ---- the realistic stand ---------------------------------------------------------------------
REALISTIC_COMMAND_PATH: dict[str, float] = {
    "dac_resolution": 20.0 / 2**16,  # [V] a 16-bit output card over +-10 V
    "valve_dead_band": 0.2,  # [V] 2 % of 10 V: proportional valves' dead bands span 1-5 % of full scale
    "valve_hysteresis": 0.1,  # [V] 1 % of 10 V: proportional valves quote < 0.3-3 % of full scale
    "timing_jitter": 1e-4,  # [s] a PC-based real-time loop at 1 kHz: updates up to 10 % of a sample late
}
"""The command path of a typical stand [reconstructed: datasheet ranges, not the seed's
hardware, which the seed does not describe]: the :class:`famsim.signal.SensorSettings` fields
a ``realistic`` stand sets when the file leaves them at 0."""

ADC_COUNTS = 2**15
"""A 16-bit input card over +-10 V with a 0-10 V transducer: 32768 counts over the
transducer's span."""

REALISTIC_VALVE: dict[str, float] = {
    "flow_asymmetry": 0.1,  # filling paths 10 % above nominal, venting 10 % below (P->A vs A->R)
    "supply_droop": 0.05,  # a regulator's droop: 5 % of the set pressure at full flow
}
"""The flow side of a typical stand (``plant.valve`` fields, :mod:`famsim.fluid.supply`)."""

REALISTIC_CRITICAL_PRESSURE_RATIO = 0.3
"""An orifice (pneumatic) valve's critical pressure ratio ``b`` on a typical stand: ISO 6358
datasheets give 0.2-0.45 for spool valves (:func:`famsim.fluid.pneumatic.valve_flow_function`);
the ideal nozzle's 0.528 is the ideal stand's."""


def realistic_stand(
    plant: PlantParameters,
    sensors: SensorSettings,
    *,
    pressure_span: float | None = None,
    force_span: float = 100.0,
) -> tuple[PlantParameters, SensorSettings]:
    """``(plant, sensors)`` with every stand effect the caller left off (0) at its typical
    value: :data:`REALISTIC_COMMAND_PATH` on the sensors, :data:`REALISTIC_VALVE` on the
    valve (and :data:`REALISTIC_CRITICAL_PRESSURE_RATIO` on an orifice valve), and ADC steps of ``span / ADC_COUNTS`` on the analog channels that have none:
    the pressure transducer over ``pressure_span`` [Pa] (default the supply pressure) and
    the load cell over ``force_span`` [N] (a 100 N cell). An encoder's count is left as it
    is (it is already quantised); a string potentiometer (noise, no count) gets the ADC's
    step over a 100 mm span."""
    import dataclasses

    from famsim.params import ValveModel

    span = plant.fluid.supply_pressure if pressure_span is None else float(pressure_span)
    changes: dict[str, float] = {
        k: v for k, v in REALISTIC_COMMAND_PATH.items() if getattr(sensors, k) == 0.0
    }
    if sensors.pressure_resolution == 0.0:
        changes["pressure_resolution"] = span / ADC_COUNTS
    if sensors.force_resolution == 0.0:
        changes["force_resolution"] = force_span / ADC_COUNTS
    if sensors.position_resolution == 0.0 and sensors.position_noise > 0.0:
        changes["position_resolution"] = 0.1 / ADC_COUNTS
    valve = {k: v for k, v in REALISTIC_VALVE.items() if getattr(plant.valve, k) == 0.0}
    if plant.valve.model == ValveModel.ORIFICE and plant.valve.critical_pressure_ratio == 0.0:
        valve["critical_pressure_ratio"] = REALISTIC_CRITICAL_PRESSURE_RATIO
    return (
        plant.replace(valve=dataclasses.replace(plant.valve, **valve)) if valve else plant,
        dataclasses.replace(sensors, **changes),
    )
