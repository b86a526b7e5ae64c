"""Links from the computer to the motor controller: serial (framed), I²C (one byte or framed).

The in-process sim link (``--robot sim``) is tdlab's emulated robot: :mod:`tdlab.emulator.sim_link`, which
``tdlab drive`` hands to the drive loop (this package imports nothing of tdlab beyond ``runtime.py``).

Standard library only; pyserial and smbus2 are imported when their backend is
chosen (:func:`require` names the missing package in one line).  Every link has

* ``command(code, ttl_ms)``: send one command byte; returns the robot's ACK
  status (one-byte I²C: always ``ACCEPTED``, the thesis' protocol has no reply),
* ``sense()``: the robot's latest :class:`~frames.Readings` (framed links only),
* ``stop()``: send the stop code, trying every retry, never raising,
* ``close()``, and ``counters`` (frames sent, retries, refused replies, bus errors).

A request that gets no valid answer is sent again (same ``seq``, so the robot
never runs a command twice) up to ``retries`` times, ``ack_timeout_ms`` apart;
then :class:`LinkError` ends the drive, which stops the robot.

A framed link begins with a handshake (:meth:`FramedLink.handshake`: HELLO →
WELCOME) that fixes the session number; from then on an answer of another
session, or whose seq is not newer than the robot's last accepted one
(:func:`frames.seq_newer`), is refused and counted (``stale_session``,
``stale_seq``), as the robot refuses such frames from the computer.
"""

from __future__ import annotations

import importlib
import os
import time
from abc import ABC, abstractmethod

from . import frames


class LinkError(RuntimeError):
    """The link failed: no valid answer after every retry, a closed port, or repeated bus errors."""


class MissingPackage(RuntimeError):
    """A backend's hardware library is not installed; the message names the package."""


def require(module: str, package: str, backend: str):
    """Import ``module`` for ``backend``, or raise :class:`MissingPackage` naming ``package``."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise MissingPackage("the {} backend needs the {} package: pip install {}".format(backend, package,
                                                                                        package)) from None


def _first_seq() -> int:
    """A random first sequence number, so that a restarted drive is never taken for a retransmission."""
    return int.from_bytes(os.urandom(2), "big")


def _close_quietly(resource) -> None:
    """Close a port or bus on the way out; a link already broken must not hide why the drive ended."""
    try:
        resource.close()
    except Exception:  # noqa: BLE001
        pass


class FramedLink(ABC):
    """Request/answer exchanges of frames with retries; subclasses move the bytes."""

    name = "framed"

    def __init__(self, ack_timeout_ms: float, retries: int, stop_code: int):
        self.ack_timeout = ack_timeout_ms / 1000.0
        self.retries = retries
        self.stop_code = stop_code
        self.seq = _first_seq()
        self.session = None  # fixed by the robot's WELCOME
        self.welcome = None  # what the robot said it has (frames.Welcome)
        self._robot_seq = None  # the seq of the robot's last accepted frame
        self.counters = {"sent": 0, "retries": 0, "rejected": 0, "unanswered": 0, "stale_answers": 0,
                         "stale_session": 0, "stale_seq": 0, "bus_errors": 0}

    @abstractmethod
    def _send(self, body: bytes) -> None:
        """Send one frame body over the link (serial: COBS-framed; I2C: one write transaction)."""

    @abstractmethod
    def _answers(self, deadline: float):
        """Checked frames that arrive before ``deadline`` (refused ones are counted, not returned)."""

    def _fresh(self, answer: frames.Frame) -> bool:
        """Whether an answer is of this session and newer than the robot's last one; counts it if not."""
        if answer.session != self.session:
            self.counters["stale_session"] += 1
            return False
        if self._robot_seq is not None and not frames.seq_newer(answer.seq, self._robot_seq):
            self.counters["stale_seq"] += 1
            return False
        self._robot_seq = answer.seq
        return True

    def handshake(self) -> frames.Welcome:
        """HELLO → WELCOME: a new session (the robot stops whatever ran); returns what the robot has."""
        nonce = int.from_bytes(os.urandom(2), "big")
        seq = self.seq
        self.seq = (self.seq + 1) & 0xFFFF
        body = frames.pack_body(frames.HELLO, seq, frames.hello_payload(nonce), 0)
        for attempt in range(self.retries + 1):
            if attempt:
                self.counters["retries"] += 1
            self._send(body)
            self.counters["sent"] += 1
            for answer in self._answers(time.monotonic() + self.ack_timeout):
                if answer.type == frames.WELCOME and answer.payload[:2] == nonce.to_bytes(2, "big"):
                    self.session, self._robot_seq = answer.session, answer.seq
                    self.welcome = frames.parse_welcome(answer.payload)
                    return self.welcome
                self.counters["stale_answers"] += 1  # another session's frame, or no answer to this HELLO
            self.counters["unanswered"] += 1
        raise LinkError("no WELCOME to HELLO seq {} after {} tries of {:g} ms".format(
            seq, self.retries + 1, self.ack_timeout * 1000))

    def _exchange(self, frame_type: int, payload: bytes, answer_type: int) -> frames.Frame:
        if self.session is None:
            self.handshake()
        seq = self.seq
        self.seq = (self.seq + 1) & 0xFFFF
        body = frames.pack_body(frame_type, seq, payload, self.session)
        for attempt in range(self.retries + 1):
            if attempt:
                self.counters["retries"] += 1
            self._send(body)
            self.counters["sent"] += 1
            deadline = time.monotonic() + self.ack_timeout
            for answer in self._answers(deadline):
                if not self._fresh(answer):
                    continue
                if answer.type == answer_type and answer.payload[:2] == seq.to_bytes(2, "big"):
                    return answer
                self.counters["stale_answers"] += 1  # an answer to an earlier try: its request was already served
            self.counters["unanswered"] += 1
        raise LinkError("no valid answer to {} seq {} after {} tries of {:g} ms".format(
            frames.TYPES[frame_type], seq, self.retries + 1, self.ack_timeout * 1000))

    def command(self, code: int, ttl_ms: int) -> int:
        answer = self._exchange(frames.COMMAND, frames.command_payload(code, ttl_ms), frames.ACK)
        return frames.parse_ack(answer.payload)[1]

    def sense(self) -> frames.Readings:
        return frames.parse_readings(self._exchange(frames.SENSE, b"", frames.READINGS).payload)

    def wait_ready(self, timeout_ms: float, rays=None) -> float:
        """Open a session (HELLO until the robot answers), for up to ``timeout_ms``; returns how long it took (ms).

        An Arduino Uno resets when its USB serial port is opened and needs
        about 1.6 s to boot, so the first requests go unanswered.  The tries
        made while waiting are not counted as the drive's.  ``rays`` (the
        configuration's sensor angles, degrees): the robot's WELCOME must
        report the same sensors, in the same order, or ConfigError names both.
        """
        started = time.monotonic()
        while True:
            try:
                welcome = self.handshake()
                break
            except LinkError:
                if (time.monotonic() - started) * 1000.0 >= timeout_ms:
                    raise LinkError("the robot did not answer within {:g} ms of opening the link "
                                    "(config.link.startup_ms)".format(timeout_ms)) from None
        waited = round((time.monotonic() - started) * 1000.0, 3)
        if rays is not None:
            check_rays(rays, welcome)
        self.counters = dict.fromkeys(self.counters, 0)
        self.counters["startup_ms"] = waited
        return waited

    def stop(self) -> bool:
        """Send the stop code (ttl 0); True if the robot acknowledged it.  Never raises."""
        try:
            self.command(self.stop_code, 0)
            return True
        except Exception:  # noqa: BLE001 - stopping must not fail the way out; the watchdog is the last resort
            return False

    def close(self) -> None:
        pass


class SerialLink(FramedLink):
    """COBS frames with crc over a serial port (pyserial): ``serial:PORT[@BAUD]``."""

    name = "serial"

    def __init__(self, port: str, baud: int, ack_timeout_ms: float, retries: int, stop_code: int, serial=None):
        super().__init__(ack_timeout_ms, retries, stop_code)
        serial = serial or require("serial", "pyserial", "serial")
        self.port = port
        try:
            self._port = serial.Serial(port, baud, timeout=0.002, write_timeout=1.0)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise LinkError("serial:{}: cannot open the port ({})".format(port, exc)) from None
        self._serial = serial
        self._reader = frames.FrameReader()
        self._port.reset_input_buffer()

    def _send(self, body: bytes) -> None:
        try:
            # A leading delimiter ends whatever partial frame line noise left in the robot's buffer.
            self._port.write(bytes([frames.DELIMITER]) + frames.cobs_encode(body) + bytes([frames.DELIMITER]))
            self._port.flush()
        except (self._serial.SerialException, OSError) as exc:
            raise LinkError("serial:{}: cannot write ({})".format(self.port, exc)) from None

    def _answers(self, deadline: float):
        while True:
            try:
                waiting = self._port.in_waiting
                data = self._port.read(max(1, waiting))
            except (self._serial.SerialException, OSError) as exc:
                raise LinkError("serial:{}: cannot read ({})".format(self.port, exc)) from None
            before = self._reader.rejected
            completed = self._reader.feed(data)
            self.counters["rejected"] += self._reader.rejected - before
            for frame in completed:
                yield frame
            if time.monotonic() >= deadline:
                return

    @property
    def reject_reasons(self) -> dict:
        return dict(self._reader.reasons)

    def close(self) -> None:
        _close_quietly(self._port)


class I2CLink(FramedLink):
    """The Arduino as an I²C slave (smbus2): ``i2c:BUS:ADDRESS``, one-byte codes or framed.

    One-byte mode (the thesis'): ``write_byte(address, code)``, nothing comes
    back; bus errors (NACK, arbitration lost: ``OSError``) are retried
    ``retries`` times.  Framed mode: the body is one block write, the answer one
    32-byte read (``i2c_rdwr``), checked like a serial frame.
    """

    name = "i2c"

    def __init__(self, bus, address: int, mode: str, ack_timeout_ms: float, retries: int, stop_code: int,
                 smbus=None):
        super().__init__(ack_timeout_ms, retries, stop_code)
        self.address, self.mode = address, mode
        self._smbus = smbus or require("smbus2", "smbus2", "i2c")
        if isinstance(bus, int):
            try:
                self._bus = self._smbus.SMBus(bus)
            except (OSError, FileNotFoundError) as exc:
                raise LinkError("i2c:{}: cannot open the bus ({})".format(bus, exc)) from None
        else:
            self._bus = bus  # an open bus object (tests pass a stand-in)
        self._pending = None

    def _bus_call(self, what: str, call, *args):
        """``call(*args)``, retrying bus errors ``retries`` times (1 ms apart), then :class:`LinkError`."""
        for attempt in range(self.retries + 1):
            try:
                return call(*args)
            except OSError as exc:
                self.counters["bus_errors"] += 1
                if attempt == self.retries:
                    raise LinkError("i2c 0x{:02x}: {} failed {} times ({})".format(
                        self.address, what, self.retries + 1, exc)) from None
                self.counters["retries"] += 1
                time.sleep(0.001)

    def command(self, code: int, ttl_ms: int) -> int:
        if self.mode == "framed":
            return super().command(code, ttl_ms)
        self._bus_call("write_byte", self._bus.write_byte, self.address, code & 0xFF)
        self.counters["sent"] += 1
        return frames.ACCEPTED

    def sense(self) -> frames.Readings:
        if self.mode != "framed":
            raise LinkError("i2c one-byte mode has no readings: use sensors.source: gpio, or link.i2c_mode: framed")
        return super().sense()

    def _send(self, body: bytes) -> None:
        self._bus_call("block write", self._bus.write_i2c_block_data, self.address, body[0], list(body[1:]))

    def _answers(self, deadline: float):
        """Read the robot's reply until it answers this request or the deadline passes.

        The firmware handles a body in ``loop()``, not in the I²C callback, so
        the first read may still return the previous reply (an answer to an
        older seq, skipped by the caller) or nothing yet (zeros, refused here);
        poll every millisecond.
        """
        while True:
            message = self._smbus.i2c_msg.read(self.address, frames.I2C_REPLY_SIZE)
            self._bus_call("read", self._bus.i2c_rdwr, message)
            data = bytes(list(message))
            if any(data):
                try:
                    yield frames.unpack_i2c_reply(data)
                except frames.FrameError:
                    self.counters["rejected"] += 1
            if time.monotonic() >= deadline:
                return
            time.sleep(0.001)

    def close(self) -> None:
        _close_quietly(self._bus)


def check_rays(rays, welcome: frames.Welcome) -> None:
    """ConfigError unless the robot's sensors (its WELCOME) are the configuration's ``rays``, in order."""
    if len(rays) != len(welcome.angles) or any(abs(float(a) - b) > 0.5 for a, b in zip(rays, welcome.angles)):
        from .config import ConfigError

        raise ConfigError("config.sensors.rays: {} but the robot's firmware reports sensors at {} degrees; "
                          "give its angles in its order (or build the firmware with TDLAB_N_RAYS and "
                          "TDLAB_RAY_ANGLES to match)".format([float(a) for a in rays], welcome.angles))


def parse_robot(text: str):
    """``sim``, ``serial:PORT[@BAUD]`` or ``i2c:BUS:ADDRESS`` → ``(kind, details)``; ValueError naming it."""
    if text == "sim":
        return "sim", {}
    if text.startswith("serial:"):
        rest = text[len("serial:"):]
        port, _, baud = rest.partition("@")
        if not port:
            raise ValueError("--robot {}: give the port, e.g. serial:/dev/ttyACM0@115200".format(text))
        if baud:
            if not baud.isdigit() or int(baud) <= 0:
                raise ValueError("--robot {}: the baud rate must be a positive integer (got {!r})".format(text, baud))
        return "serial", {"port": port, "baud": int(baud) if baud else 115200}
    if text.startswith("i2c:"):
        parts = text.split(":")
        if len(parts) not in (2, 3) or not parts[1].isdigit():
            raise ValueError("--robot {}: needs i2c:BUS[:ADDRESS], e.g. i2c:1:0x04".format(text))
        address = 0x04
        if len(parts) == 3 and parts[2]:
            try:
                address = int(parts[2], 0)
            except ValueError:
                raise ValueError("--robot {}: the address must be a number such as 0x04 (got {!r})".format(
                    text, parts[2])) from None
            if not 0x03 <= address <= 0x77:
                raise ValueError("--robot {}: a 7-bit I2C address is 0x03 ... 0x77 (got 0x{:02x})".format(
                    text, address))
        return "i2c", {"bus": int(parts[1]), "address": address}
    raise ValueError("--robot {}: must be sim, serial:PORT[@BAUD] or i2c:BUS:ADDRESS".format(text))
