"""``famsim stand serve``: a hardware-in-the-loop simulator of a stand on UDP.

It behaves as a stand's microcontroller would (:mod:`famsim.hardware.protocol`): on a
host's hello it starts a run at rest, then every sample period, on its own clock, it
applies the newest command received (older ones arriving late are dropped), sends the
measurement of that sample and integrates the rig over the period with the command held.
The rig is the varying part (:class:`ServedRig`): a slider is famsim's
:class:`famsim.stand.SimulatedStand` (its sensors' resolution and noise, its faults) on
channel 0 (:class:`SliderRig`); an antagonistic joint is the rig of
:mod:`famsim.rigs.antagonist` stepped sample by sample with the commands held, its sensors
those of :mod:`famsim.rigs.joint_loop` (angle, both pressures; the tensions as they are), the
flexor on channel 0 and the extensor on channel 1 (:class:`JointRig`). Both are integrated
with fixed steps; the wire, the clock, the lockstep and the venting are the same for both. The computational delay
is not simulated up to one sample: it is the real one, the command answering sample ``k``
reaching the stand before sample ``k + 1`` (one sample, as an experiment file's
``delay_samples = 1``), or later if the host or the wire is late. A longer latency
(``delay_samples = N > 1``, a slow DAQ path) is the wire's sample and ``N - 1`` more samples
the rig holds each command it receives (:class:`famsim.signal.DelayLine`); ``delay_samples =
0`` cannot undo the wire's sample and serves as 1.

``lockstep`` trades the clock for determinism, for tests and for checking a host's loop
against ``famsim run``: the stand then takes sample ``k + 1`` only once the command answering
sample ``k`` is in (or its host has been silent for ``command_timeout``), so that every
command acts exactly one sample after the measurement it answers, however late the host or
the machine is. A real stand never waits; a lockstep run says nothing about timing.

Impairments are injected on the wire (:class:`Impairments`): latency and jitter in both
directions, packet loss, reordering (a datagram held one extra period) and silences (the
stand sends nothing). When no command arrives for ``command_timeout`` the stand vents (every
valve to exhaust) and stays vented for the rest of the run; so does a command with the vent
flag. Loopback only: it binds 127.0.0.1.
"""

from __future__ import annotations

import heapq
import json
import math
import re
import select
import socket
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import NamedTuple, Protocol

import numpy as np

from famsim.hardware import protocol as wire
from famsim.hardware.realtime import (
    lock_memory,
    release_realtime,
    request_realtime,
    thread_usage,
    unlock_memory,
    usage_entries,
)
from famsim.params import PlantParameters
from famsim.signal import DelayLine, SensorSettings
from famsim.stand import SimulatedStand, StandStopped

LOOPBACK = "127.0.0.1"


class Reading(NamedTuple):
    """What a served rig's sensors read at one sample: ``position`` (contraction [m] or
    angle [rad]), each channel's ``pressure`` [Pa] gauge and ``tension`` [N]."""

    position: float
    pressure: tuple[float, float]
    tension: tuple[float, float]


class RigStopped(Exception):
    """The rig left its range; ``status`` is its code (the wire's ``rig_status``)."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status


class ServedRig(Protocol):
    """What the simulator steps: ``muscles`` channels, each with its ``max_commands`` [V];
    ``samples`` is the longest run it is set up for."""

    muscles: int
    samples: int
    max_commands: tuple[float, float]

    def reset(self, seed: int) -> Reading: ...

    def step(self, commands: tuple[float, float]) -> Reading:
        """Hold ``commands`` [V] for one sample; the next reading (:class:`RigStopped`)."""
        ...

    def final(self) -> dict:
        """The summary's entries on where the rig ended."""
        ...


_STATUS = re.compile(r"status (\d+)")


def rig_delay(delay_samples: int) -> int:
    """The samples a served rig itself holds a command for a stand's ``delay_samples``: the
    wire makes the first sample (the answer to sample ``k`` acts from ``k + 1``), the rig the
    rest (0 for a delay of 0 or 1, as before)."""
    return max(int(delay_samples) - 1, 0)


class SliderRig:
    """A slider on channel 0: :class:`famsim.stand.SimulatedStand`, one sample of the delay
    left to the wire (:func:`rig_delay`)."""

    muscles = 1

    def __init__(self, settings: ServeSettings, duration: float | None = None) -> None:
        s = settings
        self.stand = SimulatedStand(
            s.plant,
            replace(s.sensors, delay_samples=rig_delay(s.sensors.delay_samples)),  # the wire makes one sample
            sample_period=s.sample_period,
            dt=s.dt,
            duration=s.duration if duration is None else duration,
            method=s.method,
            faults=s.faults,
            initial_position=s.initial_position,
        )
        self.samples = self.stand.samples
        self.max_commands = (s.plant.valve.max_command, 0.0)

    @staticmethod
    def _reading(measurement) -> Reading:  # noqa: ANN001 - a famsim.stand.Measurement
        return Reading(
            float(measurement.position), (float(measurement.pressure), 0.0), (float(measurement.tension), 0.0)
        )

    def reset(self, seed: int) -> Reading:
        return self._reading(self.stand.reset(seed))

    def step(self, commands: tuple[float, float]) -> Reading:
        try:
            return self._reading(self.stand.step(commands[0]))
        except StandStopped as error:
            found = _STATUS.search(str(error))
            raise RigStopped(int(found.group(1)) if found else 255, str(error)) from None

    def final(self) -> dict:
        return {
            "final_pressure_pa": float(self.stand.state[2]),
            "final_contraction_m": float(self.stand.state[0]),
        }


@dataclass(frozen=True)
class JointSetup:
    """An antagonistic joint to serve: its compiled ``parameters``
    (:data:`famsim.rigs.antagonist.JointParameters`, the load torque included: the stand
    has the load the law does not know), ``sensors`` (:class:`famsim.rigs.joint_loop.JointSensors`;
    their ``delay_samples``' first sample is the wire's, the rest the rig's: :func:`rig_delay`) and the ``initial_state`` it rests
    in (:func:`famsim.rigs.antagonist.resting_state`)."""

    parameters: object
    sensors: object
    initial_state: tuple[float, ...]


class JointRig:
    """The antagonistic joint stepped sample by sample, as :func:`famsim.rigs.joint_loop.run_joint_loop`
    steps it: the same sensors (angle and both pressures with the same noise draws from the
    seed, the tensions as they are), the same integrator steps with both commands held, the
    same hard stops and range check. The flexor is channel 0, the extensor channel 1."""

    muscles = 2

    def __init__(self, settings: ServeSettings, duration: float | None = None) -> None:
        from famsim.integrate import method as integration_method
        from famsim.rigs import antagonist
        from famsim.simulate import steps_per_sample

        s = settings
        self.setup = s.joint
        self.p = self.setup.parameters
        self.steps = steps_per_sample(s.sample_period, s.dt, "--sample-period")
        self.samples = steps_per_sample(
            s.duration if duration is None else duration, s.sample_period, "--duration"
        )
        self.dt = float(s.dt)
        self.period = self.steps * self.dt  # as the joint loop's clock
        self.tableau = integration_method(s.method).padded()
        self.work = antagonist.work_array()
        self.sensors = self.setup.sensors.to_vector()
        self.max_commands = (float(self.p.flexor.valve.max_command), float(self.p.extensor.valve.max_command))
        self.state = np.array(self.setup.initial_state, dtype=float)
        self.sample = 0
        self.delay = DelayLine(rig_delay(self.setup.sensors.delay_samples), 2)

    def reset(self, seed: int) -> Reading:
        from famsim.rigs import antagonist

        sensors = self.setup.sensors
        noisy = sensors.angle_noise > 0.0 or sensors.pressure_noise > 0.0
        rows = self.samples + 1
        # the joint loop's draws: a longer run's first rows are a shorter one's
        self.noise = np.random.default_rng(seed).standard_normal((rows, 3)) if noisy else np.zeros((rows, 3))
        self.state = np.array(self.setup.initial_state, dtype=float)
        antagonist.enforce_limits(self.state, self.p)
        status = int(antagonist.check_state(self.state, self.p))
        if status != 0:
            raise ValueError(
                f"the joint cannot start in its resting state: {antagonist.failure_message(status, 0.0, self.state)}"
            )
        self.sample = 0
        self.delay.reset()
        return self._read()

    def _read(self) -> Reading:
        from famsim.rigs import antagonist
        from famsim.signal import measure

        z, s, noise = self.state, self.sensors, self.noise[min(self.sample, self.noise.shape[0] - 1)]
        angle = measure(z[0], s[0], s[1], noise[0])
        flexor = measure(z[2], s[2], s[3], noise[1])
        extensor = measure(z[3], s[2], s[3], noise[2])
        tension_f, tension_e = antagonist.tensions(z[0], z[1], z[2], z[3], self.p)
        return Reading(float(angle), (float(flexor), float(extensor)), (float(tension_f), float(tension_e)))

    def step(self, commands: tuple[float, float]) -> Reading:
        from famsim.rigs import antagonist

        a, b, c, stages = self.tableau
        time_ = self.sample * self.period
        flexor, extensor = self.delay.push((float(commands[0]), float(commands[1])))
        status, taken = antagonist.advance(
            time_, flexor, extensor, self.p, self.dt, a, b, c, stages, self.steps,
            self.state, self.work,
        )  # fmt: skip
        self.sample += 1
        if status != 0:
            message = antagonist.failure_message(int(status), time_ + int(taken) * self.dt, self.state)
            raise RigStopped(int(status), f"the simulated joint stopped at sample {self.sample}: {message}")
        return self._read()

    def final(self) -> dict:
        return {
            "final_angle_rad": float(self.state[0]),
            "final_pressure_pa": [float(self.state[2]), float(self.state[3])],
        }


@dataclass(frozen=True)
class Impairments:
    """What the wire does to datagrams, each direction alike.

    ``latency`` [s] added to every datagram; ``jitter`` [s] a further uniform 0..jitter;
    ``loss`` the probability a datagram is dropped; ``reorder`` the probability one is held
    an extra sample period (so that a later one overtakes it); ``silences`` ``(start [s],
    length [s])`` spans in which the stand sends nothing; ``seed`` seeds the draws."""

    latency: float = 0.0
    jitter: float = 0.0
    loss: float = 0.0
    reorder: float = 0.0
    silences: tuple[tuple[float, float], ...] = ()
    seed: int = 0

    def silent(self, time_: float) -> bool:
        return any(start <= time_ < start + length for start, length in self.silences)


@dataclass(frozen=True)
class ServeSettings:
    """A simulated stand: the plant (a slider's) and its sensors, or ``joint`` (a
    :class:`JointSetup`), the sample period [s], integrator step
    ``dt`` [s] and ``method``, the noise ``seed``, the longest run ``duration`` [s], where it
    rests at the start ``initial_position`` [m], ``faults``, the wire's ``impairments``, the
    ``command_timeout`` [s] after which it vents, ``idle_timeout`` [s], how long it waits
    for a host's hello before it gives up, and ``lockstep``: wait for each sample's answer
    instead of keeping the clock (the module's docstring says when that is wanted)."""

    plant: PlantParameters | None = None
    sensors: SensorSettings | None = None
    sample_period: float = 1e-3
    dt: float = 1e-4
    method: str = "rk4"
    seed: int = 0
    duration: float = 600.0
    initial_position: float = 0.0
    faults: tuple = ()
    impairments: Impairments = field(default_factory=Impairments)
    command_timeout: float = 0.05
    idle_timeout: float = 30.0
    realtime: bool = True
    lockstep: bool = False
    joint: JointSetup | None = None  # an antagonistic joint instead of a slider's plant

    def rig(self, duration: float | None = None) -> ServedRig:
        """The rig this stand simulates (set up for ``duration`` [s], default the stand's)."""
        return JointRig(self, duration) if self.joint is not None else SliderRig(self, duration)


class StandSimulator:
    """The simulator bound to ``127.0.0.1:port`` (0: any free port, see :attr:`port`)."""

    def __init__(self, settings: ServeSettings, port: int = 0) -> None:
        self.settings = settings
        self.socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.socket.bind((LOOPBACK, int(port)))
        self.socket.setblocking(False)
        self.port = self.socket.getsockname()[1]
        self.rng = np.random.default_rng(settings.impairments.seed)
        self.inbox: list = []  # (due ns, order, command)
        self.outbox: list = []  # (due ns, order, bytes)
        self.order = 0
        self.summary: dict = {
            "port": self.port,
            "samples": 0,
            "commands_received": 0,
            "commands_stale": 0,
            "datagrams_malformed": 0,
            "malformed": None,
            "measurements_sent": 0,
            "measurements_dropped": 0,
            "vented": False,
            "vent_reason": None,
            "vent_time_s": None,
            "ended_by": None,
            "clock_slips": 0,
            # how late the stand itself sent its samples (its clock, not lockstep): the share of
            # a host's late measurements that is the simulator's own
            "sends_late_over_100us": 0,
            "sends_late_over_half_period": 0,
            "send_lateness_max_s": 0.0,
            "rig_step_max_s": 0.0,  # the longest integration of one sample (Python and compiled)
            "rig_steps_over_half_period": 0,
            "lockstep": settings.lockstep,
        }
        self.host: tuple | None = None

    # ---- the wire -----------------------------------------------------------------------------
    def _delay_ns(self) -> int | None:
        """When a datagram is delivered from now [ns], or None when the wire drops it."""
        imp = self.settings.impairments
        if imp.loss > 0.0 and self.rng.random() < imp.loss:
            return None
        delay = imp.latency + (imp.jitter * self.rng.random() if imp.jitter > 0.0 else 0.0)
        if imp.reorder > 0.0 and self.rng.random() < imp.reorder:
            delay += self.settings.sample_period
        return int(delay * 1e9)

    def _receive(self) -> None:
        """Read every datagram waiting; valid commands go to the inbox, through the wire."""
        while True:
            try:
                data, address = self.socket.recvfrom(2048)
            except (BlockingIOError, InterruptedError):
                return
            except ConnectionRefusedError:  # an ICMP error of an earlier send: the host went away
                continue
            now = time.monotonic_ns()
            try:
                command = wire.unpack_command(data)
            except wire.ProtocolError as error:
                self.summary["datagrams_malformed"] += 1
                if self.summary["malformed"] is None:
                    self.summary["malformed"] = str(error)
                    print(f"famsim stand: refused a datagram from {address}: {error}", file=sys.stderr)
                continue
            if self.host is None:
                self.host = address
            if address != self.host:
                continue  # one host per run
            delay = self._delay_ns() if command.sequence > 0 else 0
            if delay is None:
                continue
            self.order += 1
            heapq.heappush(self.inbox, (now + delay, self.order, command))

    def _send(self, data: bytes) -> None:
        delay = self._delay_ns()
        if delay is None:
            self.summary["measurements_dropped"] += 1
            return
        self.order += 1
        heapq.heappush(self.outbox, (time.monotonic_ns() + delay, self.order, data))

    def _flush(self) -> None:
        now = time.monotonic_ns()
        while self.outbox and self.outbox[0][0] <= now:
            _, _, data = heapq.heappop(self.outbox)
            try:
                self.socket.sendto(data, self.host)
                self.summary["measurements_sent"] += 1
            except OSError:  # the host's port closed: it is gone; the timeout will vent
                pass

    def _wait(self, deadline_ns: int) -> None:
        """Until ``deadline_ns``: read commands as they arrive, send measurements when due;
        select() while far from it, spin the last 0.2 ms."""
        while True:
            self._flush()
            now = time.monotonic_ns()
            if now >= deadline_ns:
                return
            until = deadline_ns if not self.outbox else min(deadline_ns, self.outbox[0][0])
            remaining = until - now
            if remaining > 200_000:
                readable, _, _ = select.select([self.socket], [], [], (remaining - 200_000) * 1e-9)
                if readable:
                    self._receive()
            else:
                self._receive()

    def _answer_in(self, sample: int) -> bool:
        """Whether a command due now answers ``sample`` (or later), or vents or stops."""
        now = time.monotonic_ns()
        return any(
            due <= now
            and command.sequence > 0
            and (command.answered >= sample or command.flags & (wire.FLAG_VENT | wire.FLAG_STOP))
            for due, _, command in self.inbox
        )

    def _await_answer(self, sample: int, timeout_ns: int) -> bool:
        """Lockstep: until a command answering ``sample`` is due, reading commands and sending
        measurements meanwhile; False when none comes within ``timeout_ns``."""
        give_up = time.monotonic_ns() + timeout_ns
        while True:
            self._receive()
            self._flush()
            if self._answer_in(sample):
                return True
            now = time.monotonic_ns()
            if now >= give_up:
                return False
            wake = give_up
            for due, _, _ in self.inbox:
                wake = min(wake, due)
            if self.outbox:
                wake = min(wake, self.outbox[0][0])
            if wake > now:
                select.select([self.socket], [], [], (wake - now) * 1e-9)

    # ---- the run ------------------------------------------------------------------------------
    def serve(self) -> dict:
        """Wait for a host, run one session, return the summary (also what ``serve`` prints)."""
        s = self.settings
        # resident before the hello, not after: a host waits for the first measurement a short while
        lock_notes: list[str] = []
        locked = lock_memory(lock_notes) if s.realtime else False
        readable, _, _ = select.select([self.socket], [], [], s.idle_timeout)
        if readable:
            self._receive()
        if self.host is None or not self.inbox:
            if locked:
                unlock_memory()
            self.summary["ended_by"] = f"no host said hello within {s.idle_timeout:g} s"
            return self.summary
        scheduling = request_realtime(s.realtime, cpu=0, lock=False)
        scheduling.memory_locked = locked
        scheduling.notes.extend(lock_notes)
        try:
            self._run()
        finally:
            release_realtime(scheduling)
            self.summary["realtime_priority"] = scheduling.realtime_priority
            self.summary["shallow_idle"] = scheduling.shallow_idle
            self.summary["memory_locked"] = scheduling.memory_locked
            self.summary["scheduling_notes"] = scheduling.notes
        return self.summary

    def _run(self) -> None:
        s = self.settings
        rig = s.rig()
        # [ns] each sample's send after its time; written now (not first touched in the loop)
        self._lateness = np.full(rig.samples + 1, 0, dtype=np.int64)
        reading = rig.reset(s.seed)
        usage_before = thread_usage()  # from the first sample on: the rig's set-up is not the loop's
        muscles = rig.muscles
        limits = rig.max_commands
        vent = (-limits[0], -limits[1] if muscles > 1 else 0.0)  # every valve to exhaust
        period_ns = int(round(s.sample_period * 1e9))
        timeout_samples = max(1, int(math.ceil(s.command_timeout / s.sample_period - 1e-9)))
        held, held_sequence, last_command_sample = (0.0, 0.0), 0, 0
        vented, enabled, timed_out, stop = False, False, False, False
        rig_status = 0
        fault_windows = [(f.start, f.start + f.duration) for f in s.faults]
        start_ns = time.monotonic_ns()
        k = 0
        lockstep_timeout_ns = int(s.command_timeout * 1e9)
        deadline = start_ns
        half_period_ns = period_ns // 2
        while True:
            waited_out = False
            if s.lockstep and k > 0 and not vented:
                waited_out = not self._await_answer(k - 1, lockstep_timeout_ns)
                start_ns = time.monotonic_ns() - k * period_ns  # its clock: the samples taken
            else:
                deadline = start_ns + k * period_ns
                late = time.monotonic_ns() - deadline
                if late > period_ns:  # a stall of this process: slip the clock, as no timer-driven
                    start_ns += late  # stand would send a burst of samples to catch up
                    deadline += late
                    self.summary["clock_slips"] += 1
                self._wait(deadline)
            self._receive()
            now = time.monotonic_ns()
            while self.inbox and self.inbox[0][0] <= now:
                _, _, command = heapq.heappop(self.inbox)
                if command.sequence == 0:
                    last_command_sample = k  # a hello: the host is there
                    continue
                if command.sequence <= held_sequence:
                    self.summary["commands_stale"] += 1
                    continue
                self.summary["commands_received"] += 1
                held_sequence = command.sequence
                last_command_sample = k
                if command.flags & wire.FLAG_STOP:
                    stop = True
                if (command.flags & wire.FLAG_VENT or not command.flags & wire.FLAG_ENABLE) and not vented:
                    vented = True
                    self._vented(k, "the host sent the vent command", reading.pressure[:muscles])
                elif not vented:
                    enabled = True
                    held = (
                        min(max(float(command.voltage[0]), -limits[0]), limits[0]),
                        min(max(float(command.voltage[1]), -limits[1]), limits[1]) if muscles > 1 else 0.0,
                    )
            if not vented and waited_out:
                vented, timed_out = True, True
                self._vented(
                    k,
                    f"no command answering sample {k - 1} for {s.command_timeout:g} s",
                    reading.pressure[:muscles],
                )
            if not vented and k - last_command_sample >= timeout_samples:
                vented, timed_out = True, True
                self._vented(
                    k,
                    f"no command for {timeout_samples} samples ({s.command_timeout:g} s)",
                    reading.pressure[:muscles],
                )
            applied = vent if vented else held
            time_ = k * s.sample_period
            status = (
                (wire.STATUS_VENTED if vented else 0)
                | (wire.STATUS_ENABLED if enabled and not vented else 0)
                | (wire.STATUS_TIMEOUT if timed_out else 0)
                | (wire.STATUS_RIG_STOPPED if rig_status else 0)
                | (wire.STATUS_FAULT if any(a <= time_ < b for a, b in fault_windows) else 0)
            )
            packet = wire.MeasurementPacket(
                sequence=k,
                stand_time_ns=now - start_ns,
                status=status,
                muscles=muscles,
                rig_status=rig_status,
                command_sequence=held_sequence,
                position=reading.position,
                pressure=reading.pressure,
                tension=reading.tension,
                held=applied,
            )
            if not s.impairments.silent(time_):
                self._send(packet.pack())
                # sent now, before the rig is integrated over the sample (which takes a good part of
                # the host's 0.25-period phase): not at the next wait's first flush
                self._flush()
                if not s.lockstep:
                    self._count_lateness(k, time.monotonic_ns() - deadline, half_period_ns)
            self.summary["samples"] = k + 1
            self.summary.update(rig.final())
            if stop:
                self.summary["ended_by"] = "the host stopped the run"
                break
            if k + 1 >= rig.samples:
                self.summary["ended_by"] = f"the stand's duration ({s.duration:g} s) is over"
                break
            if vented and k - last_command_sample > max(timeout_samples, int(1.0 / s.sample_period)):
                self.summary["ended_by"] = "no command for 1 s after venting: the host is gone"
                break
            if not rig_status:
                step_start = time.monotonic_ns()
                try:
                    reading = rig.step(applied)
                except RigStopped as error:
                    rig_status = min(max(error.status, 1), 255)
                    self.summary["rig_stopped"] = str(error)
                    if not vented:
                        vented = True
                        self._vented(k, f"the rig stopped: {error}", reading.pressure[:muscles])
                step_ns = time.monotonic_ns() - step_start
                if step_ns > half_period_ns:
                    self.summary["rig_steps_over_half_period"] += 1
                if step_ns * 1e-9 > self.summary["rig_step_max_s"]:
                    self.summary["rig_step_max_s"] = step_ns * 1e-9
            k += 1
        self.summary.update(usage_entries(usage_before, thread_usage()))
        self._flush_all()
        if not s.lockstep and k > 0:
            sent = self._lateness[: k + 1] * 1e-9
            self.summary["send_lateness_p50_s"] = float(np.percentile(sent, 50))
            self.summary["send_lateness_p99_s"] = float(np.percentile(sent, 99))

    def _count_lateness(self, sample: int, late_ns: int, half_period_ns: int) -> None:
        if sample < self._lateness.shape[0]:
            self._lateness[sample] = late_ns
        summary = self.summary
        if late_ns > 100_000:
            summary["sends_late_over_100us"] += 1
            if late_ns > half_period_ns:
                summary["sends_late_over_half_period"] += 1
            if late_ns * 1e-9 > summary["send_lateness_max_s"]:
                summary["send_lateness_max_s"] = late_ns * 1e-9

    def _vented(self, sample: int, reason: str, pressures: tuple[float, ...]) -> None:
        """Record the vent; ``pressures`` [Pa] the channels' at it (a slider's one as a number)."""
        self.summary.update(
            vented=True,
            vent_reason=reason,
            vent_time_s=sample * self.settings.sample_period,
            pressure_at_vent_pa=float(pressures[0]) if len(pressures) == 1 else [float(v) for v in pressures],
        )
        print(
            f"famsim stand: vented at {sample * self.settings.sample_period:.3f} s: {reason}", file=sys.stderr
        )

    def _flush_all(self) -> None:
        if self.outbox:
            time.sleep(max(0.0, (self.outbox[-1][0] - time.monotonic_ns()) * 1e-9) + 0.002)
        self.outbox.sort()
        while self.outbox:
            _, _, data = self.outbox.pop(0)
            try:
                self.socket.sendto(data, self.host)
            except OSError:
                break

    def close(self) -> None:
        self.socket.close()


def parse_silences(texts: Sequence[str], to_seconds) -> tuple[tuple[float, float], ...]:  # noqa: ANN001
    """``START,LENGTH`` pairs (unit strings) as ``(start [s], length [s])``."""
    spans = []
    for text in texts:
        parts = text.split(",")
        if len(parts) != 2:
            raise ValueError(f'--silence ({text!r}) must be START,LENGTH, e.g. --silence "0.5 s,50 ms"')
        start, length = (to_seconds(part.strip(), "--silence") for part in parts)
        if start < 0 or length <= 0:
            raise ValueError(f"--silence ({text!r}): the start must be >= 0 and the length positive")
        spans.append((start, length))
    return tuple(spans)


def summary_line(summary: dict) -> str:
    return json.dumps(summary, sort_keys=True)
