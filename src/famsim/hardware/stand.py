"""``HardwareStand``: a stand on the network, behind famsim's :class:`famsim.stand.Stand`.

``reset()`` says hello until the stand's first measurement arrives and fixes the loop's
clock on it; each ``step(command)`` sends the command answering the current measurement,
waits for the next absolute deadline (sleep, then spin) and returns the newest measurement
that has arrived. The deadlines are ``t0 + k T + phase``, ``t0`` the arrival of the stand's
sample 0 and ``phase`` a quarter period, so that measurement ``k`` is in before the host
wakes for it and the command answering it reaches the stand before its sample ``k + 1``.

A sample whose measurement did not arrive (lost, late) repeats the last one
(:attr:`HardwareStand.fresh` is False); the watchdog of :mod:`famsim.hardware.run` counts
them. A datagram that is not a famsim measurement of this protocol version raises
:class:`famsim.hardware.protocol.ProtocolError`.
"""

from __future__ import annotations

import ipaddress
import select
import socket
import time
from urllib.parse import urlsplit

import numpy as np

from famsim.hardware import protocol as wire
from famsim.hardware.realtime import wait_until
from famsim.stand import Measurement

TABLE_COLUMNS = ("time", "held", "pressure", "position", "tension", "held_1", "pressure_1", "tension_1")
"""Columns of :attr:`HardwareStand.table` (SI: s, V, Pa, m or rad, N; the ``_1`` ones
channel 1's, a joint's extensor)."""


class DeviceError(ValueError):
    """The device address is wrong or the stand does not answer (bad input: exit 2)."""


def parse_device(text: str) -> tuple[str, int]:
    """``udp://127.0.0.1:PORT`` -> ``("127.0.0.1", PORT)``; loopback addresses only."""
    parts = urlsplit(text)
    example = "--device udp://127.0.0.1:9870"
    if parts.scheme != "udp":
        raise DeviceError(f"--device ({text}): famsim speaks to a stand over UDP; give e.g. {example}")
    try:
        host, port = parts.hostname, parts.port
    except ValueError:
        raise DeviceError(
            f"--device ({text}): the port must be a number from 1 to 65535, e.g. {example}"
        ) from None
    if not host or port is None or not 0 < port < 65536:
        raise DeviceError(f"--device ({text}): give the stand's address and port, e.g. {example}")
    try:
        address = ipaddress.ip_address(host)
    except ValueError:
        raise DeviceError(
            f"--device ({text}): {host!r} is not an IP address; famsim connects to loopback only, e.g. {example}"
        ) from None
    if not address.is_loopback or address.version != 4:
        raise DeviceError(
            f"--device ({text}): {host} is not a loopback address; famsim talks to stands on 127.0.0.1 only "
            f"(forward the stand's port to it), e.g. {example}"
        )
    return str(address), port


class HardwareStand:
    """A stand reached over UDP (:mod:`famsim.hardware.protocol`), following the Stand protocol.

    Parameters
    ----------
    device : ``udp://127.0.0.1:PORT``
    sample_period : [s] the loop's
    answer_timeout : [s] how long :meth:`reset` waits for the stand's first measurement
    phase : fraction of a period after a measurement's expected arrival that the loop wakes
    samples : rows of :attr:`table` kept (the run's samples)
    muscles : the channels the host drives: 1 (a slider) or 2 (a joint: flexor, extensor);
        a stand that reports another number is refused at :meth:`reset`
    """

    def __init__(
        self,
        device: str,
        sample_period: float,
        *,
        answer_timeout: float = 2.0,
        phase: float = 0.25,
        samples: int = 0,
        muscles: int = 1,
    ) -> None:
        if muscles not in (1, 2):
            raise ValueError(f"muscles ({muscles}) must be 1 (a slider) or 2 (a joint)")
        self.muscles = int(muscles)
        self.device = device
        self.address = parse_device(device)
        self.sample_period = float(sample_period)
        self.period_ns = int(round(self.sample_period * 1e9))
        self.answer_timeout = float(answer_timeout)
        self.phase_ns = int(phase * self.period_ns)
        self.socket: socket.socket | None = None
        self.sequence = 0  # of the last command sent
        self.sample = -1
        self.latest: wire.MeasurementPacket | None = None
        self.fresh = False
        self.stale_dropped = 0  # measurements older than the newest, dropped
        self.received = 0
        self.wake_ns = 0
        self.ready_ns = 0  # when the sample's measurement was in hand
        self.resynchronized = 0  # deadlines moved to follow the stand's clock
        self.deadline_ns = 0
        self.sent_ns = 0
        self.start_ns = 0
        # every measurement received, by the stand's sequence (``samples`` rows; later ones are
        # not kept): what the stand measured at each of its samples, late ones included
        self.table = np.full((max(int(samples), 0), len(TABLE_COLUMNS)), np.nan)
        self.got = np.full(self.table.shape[0], False)  # written now, not first touched in the loop
        self.newest = -1  # the highest sequence in the table

    def _open(self) -> socket.socket:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", 0))
        sock.connect(self.address)  # datagrams from anyone else are not delivered
        sock.setblocking(False)
        return sock

    def _command(self, voltage: float, flags: int, second: float = 0.0) -> None:
        self.sequence += 1
        answered = self.latest.sequence if self.latest is not None else 0
        packet = wire.CommandPacket(
            self.sequence, answered, flags, self.muscles, time.monotonic_ns(), (voltage, second)
        )
        try:
            self.socket.send(packet.pack())
        except ConnectionRefusedError:  # an ICMP port-unreachable of an earlier datagram
            pass

    def reset(self, seed: int = 0) -> Measurement:
        """Hello until the first measurement; :class:`DeviceError` if none comes in time.
        (``seed`` is the simulator's, set when it is started; a real stand has none.)"""
        self.socket = self._open()
        hello = wire.CommandPacket(0, 0, 0, self.muscles, 0, (0.0, 0.0)).pack()
        host, port = self.address
        give_up = time.monotonic() + self.answer_timeout
        refused = False
        while time.monotonic() < give_up:
            try:
                self.socket.send(hello)
            except ConnectionRefusedError:
                refused = True
            readable, _, _ = select.select([self.socket], [], [], 0.05)
            if readable:
                try:
                    data = self.socket.recv(2048)
                except ConnectionRefusedError:
                    refused = True
                    continue
                packet = wire.unpack_measurement(data)  # a ProtocolError says what is wrong
                arrived = time.monotonic_ns()
                if packet.muscles != self.muscles:
                    self.vent(stop=True)
                    self.close()
                    what = {1: "a slider (one muscle)", 2: "a joint (two muscles)"}
                    raise DeviceError(
                        f"the stand at {self.device} is {what[packet.muscles]}; this experiment drives "
                        f"{what[self.muscles]}: serve the same experiment (famsim stand serve EXPERIMENT)"
                    )
                self.latest, self.fresh, self.received = packet, True, 1
                self._keep(packet)
                self.sample = 0
                self.start_ns = arrived
                self.deadline_ns = self.wake_ns = self.ready_ns = arrived
                return self._measurement()
        self.close()
        why = " (nothing listens on that port)" if refused else ""
        raise DeviceError(
            f"the stand at {self.device} did not answer within {self.answer_timeout:g} s{why}; "
            f"start it (e.g. famsim stand serve PRESET --port {port}) or check the address"
        )

    def _keep(self, packet: wire.MeasurementPacket) -> None:
        sequence = packet.sequence
        if sequence < self.table.shape[0]:
            row = self.table[sequence]
            row[0] = sequence * self.sample_period
            row[1] = packet.held[0]
            row[2] = packet.pressure[0]
            row[3] = packet.position
            row[4] = packet.tension[0]
            row[5] = packet.held[1]
            row[6] = packet.pressure[1]
            row[7] = packet.tension[1]
            self.got[sequence] = True
            if sequence > self.newest:
                self.newest = sequence

    def _measurement(self) -> Measurement:
        p = self.latest
        return Measurement(
            p.position, p.pressure[0], p.tension[0], p.sequence * self.sample_period, p.rig_status
        )

    def _drain(self) -> None:
        """Read every datagram waiting; keep the newest measurement."""
        newest = self.latest
        fresh = False
        while True:
            try:
                data = self.socket.recv(2048)
            except (BlockingIOError, InterruptedError):
                break
            except ConnectionRefusedError:
                continue
            packet = wire.unpack_measurement(data)
            self.received += 1
            self._keep(packet)
            if packet.sequence <= newest.sequence:
                self.stale_dropped += 1
                continue
            newest, fresh = packet, True
        self.latest, self.fresh = newest, fresh

    def send(self, command: float, flags: int = wire.FLAG_ENABLE, second: float = 0.0) -> None:
        """Send ``command`` [V] (a joint's flexor; ``second`` its extensor) answering the current
        measurement (what :meth:`step` does first)."""
        self._command(float(command), flags, float(second))
        self.sent_ns = time.monotonic_ns()

    def wait(self) -> Measurement:
        """Wait for the next deadline; the newest measurement (the last one if none came).

        When no new measurement is in at the deadline, wait up to half a period for it; one
        that comes then shows the stand's clock running behind the loop's (a stand's clock
        drifts, a simulated one slips), and the loop's later deadlines move by as much: the
        loop follows the stand's clock, never the other way."""
        self.sample += 1
        self.deadline_ns = self.start_ns + self.sample * self.period_ns + self.phase_ns
        self.wake_ns = wait_until(self.deadline_ns)
        self._drain()
        if not self.fresh:
            limit = self.deadline_ns + self.period_ns // 2
            now = time.monotonic_ns()
            while now < limit:
                readable, _, _ = select.select([self.socket], [], [], (limit - now) * 1e-9)
                now = time.monotonic_ns()
                if readable:
                    self._drain()
                    if self.fresh:
                        self.start_ns += now - self.deadline_ns
                        self.resynchronized += 1
                        break
        self.ready_ns = time.monotonic_ns()
        return self._measurement()

    def step(self, command: float) -> Measurement:
        """Hold ``command`` [V] for one sample period; the measurement after it."""
        self.send(command)
        return self.wait()

    def vent(self, stop: bool = True) -> None:
        """Every valve to exhaust (sent three times: a lost datagram must not leave it filling)."""
        if self.socket is None:
            return
        flags = wire.FLAG_VENT | (wire.FLAG_STOP if stop else 0)
        for _ in range(3):
            self._command(-0.0, flags)

    def close(self) -> None:
        if self.socket is not None:
            self.socket.close()
            self.socket = None
        self.sample = -1
