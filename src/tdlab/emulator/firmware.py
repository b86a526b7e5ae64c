"""The firmware's rules in Python: the twin of ``firmware/tdlab_robot/tdlab_robot_core.h``.

Every method mirrors the C function of the same name (``tdlab_robot_run`` →
:meth:`RobotCore.run`, …), statement for statement, so that the emulated robot
answers exactly as the Arduino does; ``tests/test_firmware_frames.py`` feeds both
the same frames and compares every reply byte and servo state.
"""

from __future__ import annotations

import struct

from tdlab.device import frames

WATCHDOG_MS = 500
FORWARD, LEFT, RIGHT, BACKWARD, NOTHING = 1, 2, 3, 4, 5
PULSE_STOP, PULSE_DETACHED = 1500, 0
MOTION_MS = {FORWARD: 200, LEFT: 200, RIGHT: 200, BACKWARD: 600}
PULSES = {FORWARD: (1700, 1300), LEFT: (1700, 1700), RIGHT: (1300, 1300), BACKWARD: (1300, 1700)}


class Sensors:
    """What the robot measured: per ray the distance (mm, or NO_ECHO / OUT_OF_RANGE) and when (ms, None = never).

    ``angles`` (degrees, + = left) and ``n_whiskers`` are what the robot has: its WELCOME reports them.
    """

    def __init__(self, distance_mm=(), measured_ms=(), whiskers: int = 0, angles=(), n_whiskers: int = 2):
        self.distance_mm, self.measured_ms, self.whiskers = list(distance_mm), list(measured_ms), whiskers
        self.angles, self.n_whiskers = list(angles), n_whiskers


def session_after(session: int) -> int:
    """The session number after ``session`` (0 is never one)."""
    return 1 if session == 0xFFFF else session + 1


class RobotCore:
    """The motor controller's state machine; time is passed in as milliseconds."""

    def __init__(self, watchdog_ms: int = WATCHDOG_MS, first_session: int = 1):
        self.watchdog_ms = watchdog_ms or WATCHDOG_MS
        self.code = 0  # the running motion 1 ... 5, or 0 when detached
        self.moving = False
        self.motion_end = 0
        self.last_command = 0
        self.fed = False
        self.session = 0  # the open session's number; 0: none
        self.next_session = first_session or 1
        self.last_type = 0  # type and seq of the last accepted frame
        self.last_seq = 0
        self.hello_nonce = 0
        self.tx_seq = 0
        self.rejected = 0  # every refused frame, stale ones included
        self.stale = 0  # frames refused for their session or seq
        self.stale_latched = False
        self.watchdog_latched = False
        self.watchdog_stops = 0

    def pulses(self):
        """``(left_us, right_us)`` of the servos now; 0 = detached."""
        if self.code != 0 and not self.moving:
            return (PULSE_STOP, PULSE_STOP)
        if self.moving:
            return PULSES.get(self.code, (PULSE_DETACHED, PULSE_DETACHED))
        return (PULSE_DETACHED, PULSE_DETACHED)

    def run(self, code: int, ttl_ms: int, now: int) -> int:
        self.last_command = now
        self.fed = True
        duration = MOTION_MS.get(code, 0)
        if duration > 0:
            duration = min(duration, ttl_ms)
            self.code = code
            self.moving = duration > 0
            self.motion_end = now + duration
            return frames.ACCEPTED
        self.moving = False
        if code == NOTHING:
            self.code = code
            return frames.ACCEPTED
        self.code = 0
        return frames.STOPPED

    def on_code(self, code: int, now: int) -> None:
        """The thesis' one-byte I²C command."""
        self.run(code, 0xFFFF, now)

    def tick(self, now: int) -> bool:
        """End finished motions, enforce the watchdog; True if the watchdog stopped the servos now.

        As in C: the watchdog waits for a running (bounded) motion to end before it detaches.
        """
        if self.moving and now >= self.motion_end:
            self.moving = False
        if self.fed and self.code != 0 and not self.moving and now >= self.last_command + self.watchdog_ms:
            self.code = 0
            self.moving = False
            self.watchdog_latched = True
            self.watchdog_stops += 1
            return True
        return False

    def _pack(self, frame_type: int, payload: bytes) -> bytes:
        reply = frames.pack_body(frame_type, self.tx_seq, payload, self.session)
        self.tx_seq = (self.tx_seq + 1) & 0xFFFF
        return reply

    def _stale(self):
        self.stale = (self.stale + 1) & 0xFFFF
        self.rejected = (self.rejected + 1) & 0xFFFF
        self.stale_latched = True

    def on_body(self, body: bytes, now: int, sensors: Sensors):
        """``(reply_body or None, refusal reason or None, tripped)`` for one received body."""
        tripped = self.tick(now)
        try:
            frame = frames.unpack_body(body)
            if frame.type not in (frames.COMMAND, frames.SENSE, frames.HELLO):
                raise frames.FrameError("type", "a robot receives COMMAND, SENSE and HELLO only")
        except frames.FrameError as exc:
            self.rejected = (self.rejected + 1) & 0xFFFF
            return None, exc.reason, tripped
        seq = frame.seq
        if frame.type == frames.HELLO:
            (nonce,) = struct.unpack(">H", frame.payload)
            if not (self.session and self.last_type == frames.HELLO and self.last_seq == seq
                    and self.hello_nonce == nonce):
                self.session, self.next_session = self.next_session, session_after(self.next_session)
                self.last_type, self.last_seq, self.hello_nonce = frames.HELLO, seq, nonce
                self.code, self.moving = 0, False  # a new session: whatever the last one ran stops
            angles = sensors.angles[:frames.MAX_RAYS]
            return self._pack(frames.WELCOME, frames.welcome_payload(self.hello_nonce, self.watchdog_ms,
                                                                     sensors.n_whiskers, angles)), None, tripped
        if self.session == 0 or frame.session != self.session:
            self._stale()
            return None, "stale-session", tripped
        again = seq == self.last_seq and frame.type == self.last_type
        if not again and not frames.seq_newer(seq, self.last_seq):
            self._stale()
            return None, "stale-seq", tripped
        self.last_type, self.last_seq = frame.type, seq
        if frame.type == frames.COMMAND:
            code, ttl = frames.parse_command(frame.payload)
            if again:
                self.last_command = now  # a retransmission is still a sign of life
                status = frames.DUPLICATE
            else:
                status = self.run(code, ttl, now)
            return self._pack(frames.ACK, frames.ack_payload(seq, status)), None, tripped
        flags = ((frames.FLAG_MOVING if self.moving else 0) | (frames.FLAG_WATCHDOG if self.watchdog_latched else 0)
                 | (frames.FLAG_DETACHED if self.code == 0 else 0) | (frames.FLAG_STALE if self.stale_latched else 0))
        self.watchdog_latched = False
        self.stale_latched = False
        rays = []
        for distance, measured in list(zip(sensors.distance_mm, sensors.measured_ms))[:frames.MAX_RAYS]:
            # as in C: a measurement stamped after `now` is fresh (age 0), never "never measured"
            age = 0xFFFF if measured is None else max(0, min(now - measured, 0xFFFF))
            rays.append((distance, age))
        payload = frames.readings_payload(seq, flags, sensors.whiskers, self.rejected, rays)
        return self._pack(frames.READINGS, payload), None, tripped
