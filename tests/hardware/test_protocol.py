"""The wire protocol: datagrams round-trip, sit where the README's byte tables say, and
anything else is refused with what is wrong."""

from __future__ import annotations

import re
import struct
from pathlib import Path

import pytest

from famsim.hardware import protocol as wire

README = Path(__file__).resolve().parents[2] / "README.md"
TYPES = {"char[2]": "2s", "uint8": "B", "uint16": "H", "uint32": "I", "uint64": "Q", "float64": "d"}

MEASUREMENT = wire.MeasurementPacket(
    sequence=4_000_000_000,
    stand_time_ns=123_456_789_012,
    status=wire.STATUS_ENABLED | wire.STATUS_FAULT,
    muscles=1,
    rig_status=0,
    command_sequence=77,
    position=0.0118,
    pressure=(310e3, 0.0),
    tension=(-2.5, 0.0),
    held=(3.25, 0.0),
)
COMMAND = wire.CommandPacket(
    sequence=78, answered=77, flags=wire.FLAG_ENABLE, muscles=2, host_time_ns=99, voltage=(-10.0, 4.5)
)


def test_datagrams_round_trip():
    data = MEASUREMENT.pack()
    assert len(data) == wire.MEASUREMENT_SIZE == 80
    assert wire.unpack_measurement(data) == MEASUREMENT
    data = COMMAND.pack()
    assert len(data) == wire.COMMAND_SIZE == 40
    assert wire.unpack_command(data) == COMMAND


def test_sequence_numbers_wrap_at_32_bits():
    packet = wire.CommandPacket((1 << 32) + 5, 3, 0, 1, 0, (0.0, 0.0))
    assert wire.unpack_command(packet.pack()).sequence == 5


def _readme_table(title: str) -> list[tuple[int, int, str, str]]:
    text = README.read_text(encoding="utf-8")
    section = text.split(title, 1)[1].split("\n\n", 2)[1]
    rows = []
    for line in section.splitlines()[2:]:
        cells = [cell.strip() for cell in line.strip("|").split("|")]
        rows.append((int(cells[0]), int(cells[1]), cells[2], cells[3]))
    return rows


@pytest.mark.parametrize(
    ("title", "packet", "size"),
    [
        ("Measurement, stand to host, 80 bytes:", MEASUREMENT, wire.MEASUREMENT_SIZE),
        ("Command, host to stand, 40 bytes:", COMMAND, wire.COMMAND_SIZE),
    ],
)
def test_the_readme_byte_tables_are_the_wire(title, packet, size):
    """Each field read at the README's offset with the README's type is the packet's value:
    someone writing the stand's side from the table reads what famsim sends."""
    rows = _readme_table(title)
    data = packet.pack()
    assert rows[-1][0] + rows[-1][1] == size  # the table covers the datagram, no gap at the end
    offset = 0
    for start, width, kind, name in rows:
        assert start == offset, f"{name} starts at {start}, the field before ends at {offset}"
        assert struct.calcsize("<" + TYPES[kind]) == width
        (value,) = struct.unpack_from("<" + TYPES[kind], data, start)
        field, index = re.fullmatch(r"(\w+)(?:\[(\d)\])?", name).groups()
        if field == "magic":
            expected = wire.MAGIC
        elif field == "version":
            expected = wire.VERSION
        elif field == "kind":
            expected = wire.KIND_MEASUREMENT if packet is MEASUREMENT else wire.KIND_COMMAND
        elif field == "reserved":
            expected = 0
        else:
            expected = getattr(packet, field)
            if index is not None:
                expected = expected[int(index)]
        assert value == expected, name
        offset = start + width


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (b"hello stand", "malformed datagram"),
        (b"", "malformed datagram"),
        (b"FM\x09\x01" + bytes(76), "protocol version mismatch: the datagram is version 9"),
        (MEASUREMENT.pack()[:-1], "this one is 79"),
        (COMMAND.pack(), "kind 2 where a measurement"),
        (MEASUREMENT.pack()[:18] + b"\x03" + MEASUREMENT.pack()[19:], "3 muscles"),
    ],
)
def test_malformed_measurements_are_refused_with_what_is_wrong(data, message):
    with pytest.raises(wire.ProtocolError, match=re.escape(message)):
        wire.unpack_measurement(data)


def test_malformed_commands_are_refused():
    with pytest.raises(wire.ProtocolError, match="kind 1 where a command"):
        wire.unpack_command(MEASUREMENT.pack())
    with pytest.raises(wire.ProtocolError, match="version mismatch"):
        wire.unpack_command(b"FM\x02\x02" + COMMAND.pack()[4:])
