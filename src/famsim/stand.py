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
from famsim.signal import SensorSettings, measure, noise_for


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
        self.pending = 0.0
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
        applied = command
        if int(self.sensors.delay_samples) == 1:
            applied, self.pending = self.pending, command
        self.applied = applied
        plant = self._plant_now()
        lag, stuck = plant.valve.lag_rate, False
        if self.encoded.table.shape[0] > 0:
            lag, stuck = valve_faults_at(self.encoded.table, self.sample, plant.valve.lag_rate)
        target = self.state[slider.VALVE] if stuck else applied
        a, b, c, stages = self.tableau
        status, _ = slider.advance(
            self.sample * self.sample_period,
            target,
            lag,
            plant,
            self.dt,
            a,
            b,
            c,
            stages,
            self.steps,
            self._rates,
            self.state,
            self._no_record,
            0,
            0,
        )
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
