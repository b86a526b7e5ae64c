"""The framed link between the computer and the motor controller (protocol version 2).

Standard library only (Python 3.8+).  The same bytes are produced by the
firmware's C header ``firmware/tdlab_robot/tdlab_frame.h``; the test suite
compiles that header and checks both sides byte for byte.

A frame's *body* is::

    offset  size  field
    0       1     version      2 (VERSION); a body of another version is refused
    1       1     type         COMMAND 0x01, SENSE 0x02, HELLO 0x03 (computer → robot);
                               ACK 0x81, READINGS 0x82, WELCOME 0x83 (robot → computer)
    2       2     session      the session's number, fixed by the robot's WELCOME
                               (0 in a HELLO); big-endian
    4       2     seq          sequence number, big-endian, 0 … 65535 then wraps;
                               each side numbers the frames it sends
    6       n     payload      depends on the type (below)
    6+n     2     crc          CRC-16/XMODEM (poly 0x1021, init 0, no reflection,
                               no final xor; ``binascii.crc_hqx(data, 0)``) of
                               bytes 0 … 5+n, big-endian

Sessions and sequence numbers: a link session begins with HELLO → WELCOME; the
robot gives the session its number (the next of a counter it keeps in EEPROM,
so a number never comes back after a reset) and stops whatever ran.  Either
side accepts a frame only of the open session and only if its seq is 1 …
SEQ_WINDOW ahead of the last one it accepted from the other (mod 65536); the
same seq and type again is a retransmission (below).  Anything else (a frame
of an earlier session, a replayed or stale seq) is refused and counted: the
robot counts it in ``rejected`` and sets the STALE flag of its next READINGS;
the computer counts it in its link's ``stale_session`` / ``stale_seq``.  This
stops replays and stale frames, not a writer who reads the line and forges a
newer frame with a valid crc: the crc is no signature.

On the serial line a body is COBS-encoded (Cheshire & Baker, 1999: no 0x00
byte inside) and followed by one 0x00 delimiter, so a receiver that lost or
gained bytes resynchronises at the next 0x00.  Over I²C (framed mode) the body
is sent as one write transaction without COBS (the bus frames it), and the
robot's reply is read as one 32-byte read, padded with 0x00 after its crc.

Payloads (multi-byte fields big-endian):

* HELLO ``[nonce u16]``: opens a session (its header's session is 0, its seq
  the computer's first).  Sent again with the same seq and nonce (its WELCOME
  was lost), it gets the same WELCOME, not a new session.
* WELCOME ``[nonce u16][watchdog_ms u16][whiskers u8][n u8]`` then n times
  ``[angle_deg i8]``: the answer to a HELLO, in the new session: the HELLO's
  nonce, the firmware's watchdog, how many whiskers and which ultrasonic
  sensors it has (degrees, + = left, in the order READINGS reports them), so
  that the computer checks its configuration before the first motion.
* COMMAND ``[code u8][ttl_ms u16]``: ``code`` is the thesis' command byte
  (1 forward, 2 left, 3 right, 4 backward, 5 nothing; any other value stops
  and detaches the servos).  The command expires ``ttl_ms`` after the robot
  receives it: a longer motion is cut there.  A retransmission (the same
  ``seq`` as the last accepted frame, a COMMAND too) is acknowledged DUPLICATE
  and never run again.  Every valid COMMAND (a retransmission too) feeds the
  robot's watchdog.
* SENSE ``[]``: asks for the latest readings (a retransmission is answered again).
* ACK ``[acked_seq u16][status u8]``: the answer to a COMMAND; status 0
  ACCEPTED (running), 1 DUPLICATE (already run, not run again), 2 STOPPED (a
  stop code, or a code it does not know: servos detached).
* READINGS ``[acked_seq u16][flags u8][whiskers u8][rejected u16][n u8]``
  then n times ``[distance_mm u16][age_ms u16]``: the answer to a SENSE.
  ``flags`` bit 0 moving, bit 1 the watchdog stopped the servos since the
  last READINGS, bit 2 servos detached, bit 3 a stale frame (another
  session's, or a seq not newer) was refused since the last READINGS; ``whiskers`` bit i is whisker i
  (1 = contact closed); ``rejected`` counts every frame the robot refused
  (bad COBS, bad crc, other version, bad length, unknown type, stale) since
  it started, modulo 65536; distance 0xFFFF = no echo, 0xFFFE = beyond the
  sensor's range; age = milliseconds since the sensor last measured
  (0xFFFF: never, or longer ago).
"""

from __future__ import annotations

import binascii
import struct

VERSION = 2
DELIMITER = 0x00

COMMAND = 0x01
SENSE = 0x02
HELLO = 0x03
ACK = 0x81
READINGS = 0x82
WELCOME = 0x83
TYPES = {COMMAND: "COMMAND", SENSE: "SENSE", HELLO: "HELLO", ACK: "ACK", READINGS: "READINGS", WELCOME: "WELCOME"}

ACCEPTED, DUPLICATE, STOPPED = 0, 1, 2
ACK_STATUS = {ACCEPTED: "accepted", DUPLICATE: "duplicate", STOPPED: "stopped"}

FLAG_MOVING, FLAG_WATCHDOG, FLAG_DETACHED, FLAG_STALE = 1, 2, 4, 8
NO_ECHO = 0xFFFF
OUT_OF_RANGE = 0xFFFE
AGE_UNKNOWN = 0xFFFF

HEADER_SIZE = 6
CRC_SIZE = 2
MIN_BODY = HEADER_SIZE + CRC_SIZE
MAX_BODY = 64
I2C_REPLY_SIZE = 32  # one Arduino Wire buffer
MAX_RAYS = 8
MAX_I2C_RAYS = (I2C_REPLY_SIZE - MIN_BODY - 7) // 4  # 4 rays fit in one 32-byte I²C reply
SEQ_WINDOW = 1024  # a seq 1 … SEQ_WINDOW ahead of the last accepted one is newer

#: Expected payload length of each type (READINGS: the length for n rays).
PAYLOAD_SIZE = {COMMAND: 3, SENSE: 0, HELLO: 2, ACK: 3}


class FrameError(ValueError):
    """A frame that must be refused; ``reason`` is one of cobs, short, long, crc, version, type, length."""

    def __init__(self, reason: str, detail: str = ""):
        super().__init__("{} ({})".format(reason, detail) if detail else reason)
        self.reason = reason


def crc16(data: bytes) -> int:
    """CRC-16/XMODEM of ``data`` (``crc16(b"123456789") == 0x31C3``)."""
    return binascii.crc_hqx(bytes(data), 0)


def cobs_encode(data: bytes) -> bytes:
    """COBS encoding of ``data``: the same bytes without any 0x00 (the delimiter is not added)."""
    out = bytearray()
    block = bytearray()
    for byte in bytes(data):
        if byte == 0:
            out.append(len(block) + 1)
            out += block
            block = bytearray()
        else:
            block.append(byte)
            if len(block) == 254:
                out.append(255)
                out += block
                block = bytearray()
    out.append(len(block) + 1)
    out += block
    return bytes(out)


def cobs_decode(data: bytes) -> bytes:
    """Inverse of :func:`cobs_encode`; :class:`FrameError` ``cobs`` for a malformed encoding."""
    data = bytes(data)
    out = bytearray()
    i, n = 0, len(data)
    if n == 0:
        raise FrameError("cobs", "empty")
    while i < n:
        code = data[i]
        if code == 0:
            raise FrameError("cobs", "0x00 inside a frame")
        end = i + code
        if end > n:
            raise FrameError("cobs", "a block runs past the end")
        block = data[i + 1:end]
        if 0 in block:
            raise FrameError("cobs", "0x00 inside a frame")
        out += block
        i = end
        if code != 255 and i < n:
            out.append(0)
    return bytes(out)


def pack_body(frame_type: int, seq: int, payload: bytes = b"", session: int = 0) -> bytes:
    """The body of a frame: version, type, session, seq, payload, crc."""
    head = struct.pack(">BBHH", VERSION, frame_type, session & 0xFFFF, seq & 0xFFFF) + bytes(payload)
    if len(head) + CRC_SIZE > MAX_BODY:
        raise ValueError("frame body of {} bytes is longer than {}".format(len(head) + CRC_SIZE, MAX_BODY))
    return head + struct.pack(">H", crc16(head))


def encode(frame_type: int, seq: int, payload: bytes = b"", session: int = 0) -> bytes:
    """A frame as sent on the serial line: COBS(body) + 0x00."""
    return cobs_encode(pack_body(frame_type, seq, payload, session)) + bytes([DELIMITER])


def seq_newer(seq: int, last: int) -> bool:
    """Whether ``seq`` is 1 … SEQ_WINDOW ahead of ``last`` (mod 65536): newer, not replayed or stale."""
    return 1 <= (seq - last) & 0xFFFF <= SEQ_WINDOW


class Frame:
    """A checked frame: ``type``, ``seq``, ``payload`` (bytes) and ``session``."""

    __slots__ = ("type", "seq", "payload", "session")

    def __init__(self, frame_type: int, seq: int, payload: bytes, session: int = 0):
        self.type, self.seq, self.payload, self.session = frame_type, seq, bytes(payload), session

    def __eq__(self, other):
        return isinstance(other, Frame) and (self.type, self.seq, self.payload, self.session) == (
            other.type, other.seq, other.payload, other.session)

    def __repr__(self):
        return "Frame({}, session={}, seq={}, payload={})".format(TYPES.get(self.type, hex(self.type)), self.session,
                                                                  self.seq, self.payload.hex())


def unpack_body(body: bytes) -> Frame:
    """Check a body (length, crc, version, type, payload length); :class:`FrameError` if it is refused."""
    body = bytes(body)
    if len(body) < MIN_BODY:
        raise FrameError("short", "{} bytes".format(len(body)))
    if len(body) > MAX_BODY:
        raise FrameError("long", "{} bytes".format(len(body)))
    expected = struct.unpack(">H", body[-CRC_SIZE:])[0]
    if crc16(body[:-CRC_SIZE]) != expected:
        raise FrameError("crc")
    version, frame_type, session, seq = struct.unpack(">BBHH", body[:HEADER_SIZE])
    if version != VERSION:
        raise FrameError("version", "got {}".format(version))
    if frame_type not in TYPES:
        raise FrameError("type", "0x{:02x}".format(frame_type))
    payload = body[HEADER_SIZE:-CRC_SIZE]
    if frame_type == READINGS:
        if len(payload) < 7 or len(payload) != 7 + 4 * payload[6]:
            raise FrameError("length", "READINGS payload of {} bytes".format(len(payload)))
    elif frame_type == WELCOME:
        if len(payload) < 6 or len(payload) != 6 + payload[5]:
            raise FrameError("length", "WELCOME payload of {} bytes".format(len(payload)))
    elif len(payload) != PAYLOAD_SIZE[frame_type]:
        raise FrameError("length", "{} payload of {} bytes".format(TYPES[frame_type], len(payload)))
    return Frame(frame_type, seq, payload, session)


def decode(encoded: bytes) -> Frame:
    """A frame from its COBS encoding (without the 0x00 delimiter)."""
    return unpack_body(cobs_decode(encoded))


def unpack_i2c_reply(data: bytes) -> Frame:
    """A reply read over I²C: a body padded with 0x00 to 32 bytes (the length follows from the type)."""
    data = bytes(data)
    if len(data) < MIN_BODY:
        raise FrameError("short", "{} bytes".format(len(data)))
    frame_type = data[1]
    if frame_type == READINGS:
        if len(data) < HEADER_SIZE + 7:
            raise FrameError("short", "{} bytes".format(len(data)))
        size = HEADER_SIZE + 7 + 4 * data[HEADER_SIZE + 6] + CRC_SIZE
    elif frame_type == WELCOME:
        if len(data) < HEADER_SIZE + 6:
            raise FrameError("short", "{} bytes".format(len(data)))
        size = HEADER_SIZE + 6 + data[HEADER_SIZE + 5] + CRC_SIZE
    else:
        size = HEADER_SIZE + PAYLOAD_SIZE.get(frame_type, 0) + CRC_SIZE
    if size > len(data):
        raise FrameError("length", "needs {} bytes, got {}".format(size, len(data)))
    return unpack_body(data[:size])


class FrameReader:
    """Splits a byte stream at 0x00 delimiters into checked frames, counting what it refuses.

    ``feed(data)`` returns the frames completed by ``data``; refused frames are
    counted in ``rejected`` (and by reason in ``reasons``), never returned.
    An over-long run without a delimiter is dropped and counted as ``long``.
    """

    def __init__(self, limit: int = 2 * MAX_BODY):
        self.limit = limit
        self._buffer = bytearray()
        self._overflow = False
        self.rejected = 0
        self.reasons = {}

    def _refuse(self, reason: str) -> None:
        self.rejected += 1
        self.reasons[reason] = self.reasons.get(reason, 0) + 1

    def feed(self, data: bytes) -> list:
        frames = []
        for byte in bytes(data):
            if byte != DELIMITER:
                if len(self._buffer) >= self.limit:
                    self._overflow = True
                else:
                    self._buffer.append(byte)
                continue
            chunk, overflow = bytes(self._buffer), self._overflow
            self._buffer.clear()
            self._overflow = False
            if overflow:
                self._refuse("long")
            elif chunk:  # an empty chunk is two delimiters in a row: line noise, or a resync byte
                try:
                    frames.append(decode(chunk))
                except FrameError as exc:
                    self._refuse(exc.reason)
        return frames


# ----------------------------------------------------------------------------- payloads


def command_payload(code: int, ttl_ms: int) -> bytes:
    return struct.pack(">BH", code & 0xFF, max(0, min(int(ttl_ms), 0xFFFF)))


def parse_command(payload: bytes):
    """``(code, ttl_ms)`` of a COMMAND payload."""
    return struct.unpack(">BH", payload)


def ack_payload(acked_seq: int, status: int) -> bytes:
    return struct.pack(">HB", acked_seq & 0xFFFF, status)


def parse_ack(payload: bytes):
    """``(acked_seq, status)`` of an ACK payload."""
    return struct.unpack(">HB", payload)


def readings_payload(acked_seq: int, flags: int, whiskers: int, rejected: int, rays) -> bytes:
    """``rays`` is a sequence of ``(distance_mm, age_ms)``, each clipped to 0 … 0xFFFF."""
    rays = list(rays)
    if len(rays) > MAX_RAYS:
        raise ValueError("at most {} rays in a READINGS frame (got {})".format(MAX_RAYS, len(rays)))
    head = struct.pack(">HBBHB", acked_seq & 0xFFFF, flags & 0xFF, whiskers & 0xFF, rejected & 0xFFFF, len(rays))
    return head + b"".join(struct.pack(">HH", max(0, min(int(d), 0xFFFF)), max(0, min(int(a), 0xFFFF)))
                           for d, a in rays)


class Readings:
    """A parsed READINGS payload."""

    __slots__ = ("acked_seq", "flags", "whiskers", "rejected", "rays")

    def __init__(self, acked_seq, flags, whiskers, rejected, rays):
        self.acked_seq, self.flags, self.whiskers, self.rejected, self.rays = (acked_seq, flags, whiskers,
                                                                               rejected, rays)


def parse_readings(payload: bytes) -> Readings:
    acked_seq, flags, whiskers, rejected, n = struct.unpack(">HBBHB", payload[:7])
    rays = [struct.unpack(">HH", payload[7 + 4 * i: 11 + 4 * i]) for i in range(n)]
    return Readings(acked_seq, flags, whiskers, rejected, rays)


def hello_payload(nonce: int) -> bytes:
    return struct.pack(">H", nonce & 0xFFFF)


def welcome_payload(nonce: int, watchdog_ms: int, whiskers: int, angles) -> bytes:
    """``angles``: each ultrasonic sensor's direction in whole degrees (−128 … 127, + = left)."""
    angles = [int(round(a)) for a in angles]
    if len(angles) > MAX_RAYS or any(not -128 <= a <= 127 for a in angles):
        raise ValueError("a WELCOME holds at most {} angles of -128 ... 127 degrees (got {})".format(MAX_RAYS, angles))
    return struct.pack(">HHBB", nonce & 0xFFFF, watchdog_ms & 0xFFFF, whiskers & 0xFF, len(angles)) + struct.pack(
        ">{}b".format(len(angles)), *angles)


class Welcome:
    """A parsed WELCOME payload: what the robot has."""

    __slots__ = ("nonce", "watchdog_ms", "whiskers", "angles")

    def __init__(self, nonce, watchdog_ms, whiskers, angles):
        self.nonce, self.watchdog_ms, self.whiskers, self.angles = nonce, watchdog_ms, whiskers, angles


def parse_welcome(payload: bytes) -> Welcome:
    nonce, watchdog_ms, whiskers, n = struct.unpack(">HHBB", payload[:6])
    return Welcome(nonce, watchdog_ms, whiskers, list(struct.unpack(">{}b".format(n), payload[6:6 + n])))
