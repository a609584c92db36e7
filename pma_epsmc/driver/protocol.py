"""
The binary protocol between the host and the serial rig's microcontroller.

The specification, with the timing guarantees, is ``docs/serial-protocol.md``;
this module is its reference implementation, shared by the host backend
(:mod:`.serial_backend`) and the device emulator (:mod:`.emulator`).

Frame (little-endian)::

    A5 5A | type u8 | seq u16 | len u8 | payload (len <= 32) | crc16 u16

``crc16`` is CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) over type, seq,
len and payload.  ``seq`` counts the frames each side sends (wrapping); the
device reports the last host ``seq`` it accepted in every sample, which is how
the host sees late or lost commands.

A board may drive two valves (an antagonistic pair): its INFO says how many,
its COMMAND takes one DAC code per valve and its SAMPLE reports the second
valve's code after the first's fields.  A one-valve board's frames (INFO
without ``valves``, SAMPLE without ``dac2``, COMMAND of one code) are the
same protocol, read with the absent fields at their defaults.

SLEW tells the board the largest change of a valve's code per board period
(the host's rate limit on the board's own clock, so frames bunched by the link
cannot step the valve further); a board that predates it answers
``NAK UNKNOWN_TYPE`` and the host's own rate limit is then the only one.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum, IntFlag
import struct
from typing import NamedTuple, Sequence, TypeVar, Union

SYNC = b"\xa5\x5a"
VERSION = 1
MAX_PAYLOAD = 32
_HEADER = struct.Struct("<BHB")  # type, seq, len
_CRC = struct.Struct("<H")
#: Bytes of a frame around its payload: sync, header, crc.
OVERHEAD = len(SYNC) + _HEADER.size + _CRC.size


class Type(IntEnum):
    """Frame types; host -> device below 0x80, device -> host from 0x80."""

    HELLO = 0x01
    ARM = 0x02
    COMMAND = 0x03
    VENT = 0x04
    HEARTBEAT = 0x05
    SLEW = 0x06  # largest DAC code change per board period, every valve (0: none)
    INFO = 0x81
    ACK = 0x82
    NAK = 0x83
    SAMPLE = 0x90


class Flag(IntFlag):
    """Status bits of a sample."""

    ARMED = 0x01  # valve output enabled by ARM
    TIMEOUT = 0x02  # vented by the command timeout since the last ARM or HELLO


class NakReason(IntEnum):
    """Why the device refused a frame."""

    UNKNOWN_TYPE = 1
    BAD_LENGTH = 2
    NOT_ARMED = 3


def _crc_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return tuple(table)


_TABLE = _crc_table()


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE of ``data`` (check value of b"123456789" is 0x29B1)."""
    crc = 0xFFFF
    for byte in data:
        crc = ((crc << 8) & 0xFFFF) ^ _TABLE[((crc >> 8) ^ byte) & 0xFF]
    return crc


@dataclass(frozen=True)
class Frame:
    """One decoded frame."""

    type: int
    seq: int
    payload: bytes = b""


def encode(ftype: int, seq: int, payload: bytes = b"") -> bytes:
    """Return the bytes of one frame."""
    if len(payload) > MAX_PAYLOAD:
        raise ValueError(f"payload of {len(payload)} bytes exceeds {MAX_PAYLOAD}")
    body = _HEADER.pack(int(ftype), seq & 0xFFFF, len(payload)) + payload
    return SYNC + body + _CRC.pack(crc16(body))


class Decoder:
    """
    Byte stream -> frames, resynchronising on the sync word after any damage.

    Counters (cumulative): ``garbage`` bytes skipped outside frames,
    ``bad_frames`` (CRC mismatch or impossible length) and ``resyncs`` (times
    the stream had to be searched for the next sync word).
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self.garbage = 0
        self.bad_frames = 0
        self.resyncs = 0

    def feed(self, data: bytes) -> list[Frame]:
        """Add received bytes; return the complete, valid frames among them."""
        self._buf += data
        frames: list[Frame] = []
        buf = self._buf
        while True:
            start = buf.find(SYNC)
            if start < 0:
                # Keep a trailing first sync byte: it may start the next frame.
                keep = 1 if buf[-1:] == SYNC[:1] else 0
                self._skip(len(buf) - keep)
                break
            if start:
                self._skip(start)
            if len(buf) < len(SYNC) + _HEADER.size:
                break
            ftype, seq, length = _HEADER.unpack_from(buf, len(SYNC))
            if length > MAX_PAYLOAD:
                self.bad_frames += 1
                self._skip(1)
                continue
            end = len(SYNC) + _HEADER.size + length
            if len(buf) < end + _CRC.size:
                break
            (crc,) = _CRC.unpack_from(buf, end)
            if crc != crc16(bytes(buf[len(SYNC):end])):
                self.bad_frames += 1
                self._skip(1)
                continue
            frames.append(Frame(ftype, seq, bytes(buf[len(SYNC) + _HEADER.size:end])))
            del buf[:end + _CRC.size]
        return frames

    def _skip(self, n: int) -> None:
        if n > 0:
            self.garbage += n
            self.resyncs += 1
            del self._buf[:n]


class Info(NamedTuple):
    """INFO payload: what the device is (the host adapts to it)."""

    version: int
    adc_bits: int
    dac_bits: int
    adc_min_uv: int
    adc_max_uv: int
    dac_min_uv: int
    dac_max_uv: int
    period_us: int
    timeout_ms: int
    valves: int = 1  # valve outputs (absent from a one-valve board's INFO)


class Sample(NamedTuple):
    """SAMPLE payload: one hardware-timed ADC reading and the device's state."""

    t_us: int  # device clock, wrapping
    adc: int  # sensor ADC code
    dac: int  # valve DAC code applied while sampling
    flags: int  # Flag bits
    ack_seq: int  # last host seq accepted
    rx_errors: int  # bad frames the device received (wrapping u8)
    dac2: int = 0  # second valve's DAC code (absent from a one-valve board's SAMPLE)


class Ack(NamedTuple):
    """ACK payload: which host frame was carried out."""

    type: int
    seq: int


class Nak(NamedTuple):
    """NAK payload: a refused host frame and why."""

    reason: int
    seq: int


Message = Union[Info, Sample, Ack, Nak]

#: Payload layout of each device message (struct format, little-endian).
STRUCTS: dict[type, struct.Struct] = {
    Info: struct.Struct("<BBBiiiiIHB"),
    Sample: struct.Struct("<IHHBHBH"),
    Ack: struct.Struct("<BH"),
    Nak: struct.Struct("<BH"),
}
#: The same of a one-valve board, whose INFO and SAMPLE end before the last field.
ONE_VALVE: dict[type, struct.Struct] = {
    cls: struct.Struct(s.format[:-1]) for cls, s in STRUCTS.items() if cls in (Info, Sample)
}
_U16 = struct.Struct("<H")

M = TypeVar("M", Info, Sample, Ack, Nak)


def pack(message: Message, one_valve: bool = False) -> bytes:
    """Payload bytes of an INFO, SAMPLE, ACK or NAK message (``one_valve``: the short form)."""
    s = STRUCTS[type(message)]
    s = ONE_VALVE.get(type(message), s) if one_valve else s
    return s.pack(*message[:len(s.format) - 1])  # one field per format letter after "<"


def unpack(cls: type[M], payload: bytes) -> M:
    """
    Parse the payload of message type ``cls``; raises ValueError on a wrong length.

    A one-valve board's INFO or SAMPLE (:data:`ONE_VALVE`) reads with the
    absent last field at its default (``valves`` 1, ``dac2`` 0).
    """
    short = ONE_VALVE.get(cls)
    if short is not None and len(payload) == short.size:
        return cls(*short.unpack(payload))
    return cls(*_unpack(STRUCTS[cls], payload, cls.__name__))


def pack_u16(value: int) -> bytes:
    """Payload of COMMAND (DAC code), ARM (timeout in ms) and SLEW (codes per period)."""
    return _U16.pack(value)


def unpack_u16(payload: bytes) -> int:
    """Parse an ARM, SLEW (or a one-valve COMMAND) payload; ValueError on a wrong length."""
    return _unpack(_U16, payload, "u16")[0]


def pack_codes(codes: Sequence[int]) -> bytes:
    """COMMAND payload: one DAC code per valve, the first valve's first."""
    return b"".join(_U16.pack(c) for c in codes)


def unpack_codes(payload: bytes) -> tuple[int, ...]:
    """Parse a COMMAND payload of one or more codes; ValueError on an odd or empty one."""
    if not payload or len(payload) % _U16.size:
        raise ValueError(f"COMMAND payload of {len(payload)} bytes: not one u16 per valve")
    return tuple(c for (c,) in _U16.iter_unpack(payload))


def _unpack(s: struct.Struct, payload: bytes, what: str) -> tuple:
    if len(payload) != s.size:
        raise ValueError(f"{what} payload of {len(payload)} bytes, expected {s.size}")
    return s.unpack(payload)
