"""The wire protocol between famsim and a test stand: one UDP datagram per sample each way.

Every datagram is little-endian and packed (no padding), starts with the two magic bytes
``b"FM"``, the protocol version (:data:`VERSION`) and its kind, and is exactly the size of
its kind. The stand sends a :class:`MeasurementPacket` every sample on its own clock; the
host answers each with a :class:`CommandPacket` naming the sequence number it answers.
Values are SI: metres (or radians for a joint's angle), pascals gauge, newtons, volts,
seconds as nanoseconds of the stand's clock. Up to :data:`MUSCLES` muscles: a slider uses
channel 0, an antagonistic joint channel 0 (flexor) and 1 (extensor).

Measurement, stand -> host (:data:`MEASUREMENT_SIZE` = 80 bytes)::

    offset size type    field
    0      2    char[2] magic "FM"
    2      1    uint8   version (1)
    3      1    uint8   kind (1 = measurement)
    4      4    uint32  sequence: the stand's sample number, 0 at the start of a run
    8      8    uint64  stand_time_ns: the stand's clock at the sample [ns]
    16     2    uint16  status flags (STATUS_*)
    18     1    uint8   muscles (1 or 2)
    19     1    uint8   rig status code (0 running; else famsim.simulate.Status of the stop)
    20     4    uint32  command_sequence: the sequence of the command held from this sample
    24     8    float64 position: contraction [m] (slider) or joint angle [rad]
    32     8    float64 pressure[0] [Pa] gauge
    40     8    float64 pressure[1] [Pa] gauge (0 for a slider)
    48     8    float64 tension[0] [N] load cell
    56     8    float64 tension[1] [N] (0 for a slider)
    64     8    float64 held[0]: the valve command held from this sample to the next [V]
    72     8    float64 held[1] [V] (0 for a slider)

Command, host -> stand (:data:`COMMAND_SIZE` = 40 bytes)::

    offset size type    field
    0      2    char[2] magic "FM"
    2      1    uint8   version (1)
    3      1    uint8   kind (2 = command)
    4      4    uint32  sequence: the host's command number (0 for the hello before a run)
    8      4    uint32  answered: the measurement sequence this command answers
    12     2    uint16  flags (FLAG_*)
    14     1    uint8   muscles (1 or 2)
    15     1    uint8   reserved (0)
    16     8    uint64  host_time_ns: the host's clock when it sent the command [ns]
    24     8    float64 voltage[0] [V]
    32     8    float64 voltage[1] [V] (0 for a slider)

A stand applies, at each of its samples, the newest command it has received (the highest
``sequence``; an older one arriving late is dropped) and holds it until a newer one comes.
``FLAG_VENT`` (or no ``FLAG_ENABLE``) sends every valve to exhaust; a stand that receives no
command for its timeout vents on its own and sets ``STATUS_VENTED | STATUS_TIMEOUT``.
``FLAG_STOP`` ends the run: the stand vents and stops sending. A host's first datagram is a
hello (sequence 0, no flags): the stand starts its run (sequence 0) when it receives it.

A datagram of the wrong size, magic, kind or version raises :class:`ProtocolError` with what
was wrong; it is never read as numbers.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

MAGIC = b"FM"
VERSION = 1
MUSCLES = 2
KIND_MEASUREMENT, KIND_COMMAND = 1, 2

# status flags of a measurement
STATUS_VENTED = 1 << 0  # every valve is at exhaust
STATUS_ENABLED = 1 << 1  # a host command is in effect
STATUS_TIMEOUT = 1 << 2  # the stand vented because commands stopped arriving
STATUS_RIG_STOPPED = 1 << 3  # the rig left its range (rig status code says why)
STATUS_FAULT = 1 << 4  # an injected fault acts (simulator only)

# flags of a command
FLAG_ENABLE = 1 << 0
FLAG_VENT = 1 << 1
FLAG_STOP = 1 << 2

_HEADER = "<2sBB"
MEASUREMENT_FORMAT = _HEADER + "IQHBBI" + "ddddddd"
COMMAND_FORMAT = _HEADER + "IIHBBQ" + "dd"
MEASUREMENT_SIZE = struct.calcsize(MEASUREMENT_FORMAT)
COMMAND_SIZE = struct.calcsize(COMMAND_FORMAT)
_MEASUREMENT = struct.Struct(MEASUREMENT_FORMAT)
_COMMAND = struct.Struct(COMMAND_FORMAT)
assert (MEASUREMENT_SIZE, COMMAND_SIZE) == (80, 40)  # the byte tables above and in the README
_UINT32 = 1 << 32


class ProtocolError(ValueError):
    """A datagram famsim cannot read (size, magic, kind or version); the message says which."""


@dataclass(frozen=True)
class MeasurementPacket:
    """One sample from the stand (SI units; see the module's byte table)."""

    sequence: int
    stand_time_ns: int
    status: int
    muscles: int
    rig_status: int
    command_sequence: int
    position: float
    pressure: tuple[float, float]
    tension: tuple[float, float]
    held: tuple[float, float]

    def pack(self) -> bytes:
        return _MEASUREMENT.pack(
            MAGIC,
            VERSION,
            KIND_MEASUREMENT,
            self.sequence % _UINT32,
            self.stand_time_ns,
            self.status,
            self.muscles,
            self.rig_status,
            self.command_sequence % _UINT32,
            self.position,
            self.pressure[0],
            self.pressure[1],
            self.tension[0],
            self.tension[1],
            self.held[0],
            self.held[1],
        )


@dataclass(frozen=True)
class CommandPacket:
    """One command to the stand (volts; see the module's byte table)."""

    sequence: int
    answered: int
    flags: int
    muscles: int
    host_time_ns: int
    voltage: tuple[float, float]

    def pack(self) -> bytes:
        return _COMMAND.pack(
            MAGIC,
            VERSION,
            KIND_COMMAND,
            self.sequence % _UINT32,
            self.answered % _UINT32,
            self.flags,
            self.muscles,
            0,
            self.host_time_ns,
            self.voltage[0],
            self.voltage[1],
        )


def _check_header(data: bytes, kind: int, size: int, what: str) -> None:
    if len(data) < 4 or data[:2] != MAGIC:
        raise ProtocolError(
            f"malformed datagram ({len(data)} bytes starting {bytes(data[:8])!r}): not a famsim {what} "
            f"(it must start with b'FM'); is the device a famsim stand?"
        )
    if data[2] != VERSION:
        raise ProtocolError(
            f"protocol version mismatch: the datagram is version {data[2]}, famsim speaks version {VERSION}; "
            f"update the stand's firmware or famsim so that both speak the same version"
        )
    if data[3] != kind:
        raise ProtocolError(f"malformed datagram: kind {data[3]} where a {what} (kind {kind}) was expected")
    if len(data) != size:
        raise ProtocolError(
            f"malformed datagram: a {what} of version {VERSION} is {size} bytes, this one is {len(data)}"
        )


def unpack_measurement(data: bytes) -> MeasurementPacket:
    """A measurement datagram read; :class:`ProtocolError` if it is not a valid one."""
    _check_header(data, KIND_MEASUREMENT, MEASUREMENT_SIZE, "measurement")
    values = _MEASUREMENT.unpack(data)
    muscles = values[6]
    if muscles not in (1, 2):
        raise ProtocolError(f"malformed measurement: {muscles} muscles (1 or 2 are possible)")
    return MeasurementPacket(
        sequence=values[3],
        stand_time_ns=values[4],
        status=values[5],
        muscles=muscles,
        rig_status=values[7],
        command_sequence=values[8],
        position=values[9],
        pressure=(values[10], values[11]),
        tension=(values[12], values[13]),
        held=(values[14], values[15]),
    )


def unpack_command(data: bytes) -> CommandPacket:
    """A command datagram read; :class:`ProtocolError` if it is not a valid one."""
    _check_header(data, KIND_COMMAND, COMMAND_SIZE, "command")
    values = _COMMAND.unpack(data)
    if values[6] not in (1, 2):
        raise ProtocolError(f"malformed command: {values[6]} muscles (1 or 2 are possible)")
    return CommandPacket(
        sequence=values[3],
        answered=values[4],
        flags=values[5],
        muscles=values[6],
        host_time_ns=values[8],
        voltage=(values[9], values[10]),
    )


def byte_table_markdown() -> str:
    """The two byte tables as Markdown (the README's section is checked against it)."""
    rows = ["| datagram | bytes | format (Python struct) |", "|---|---|---|"]
    rows.append(f"| measurement | {MEASUREMENT_SIZE} | `{MEASUREMENT_FORMAT}` |")
    rows.append(f"| command | {COMMAND_SIZE} | `{COMMAND_FORMAT}` |")
    return "\n".join(rows)
