"""The firmware's rules in Python: the twin of ``firmware/tdlab_robot/tdlab_robot_core.h``.

Every method mirrors the C function of the same name (``tdlab_robot_run`` →
:meth:`RobotCore.run`, …), statement for statement, so that the emulated robot
answers exactly as the Arduino does; ``tests/test_firmware_core.py`` feeds both
the same frames and compares every reply byte and servo state.
"""

from __future__ import annotations

from tdlab.device import frames

WATCHDOG_MS = 500
FORWARD, LEFT, RIGHT, BACKWARD, NOTHING = 1, 2, 3, 4, 5
PULSE_STOP, PULSE_DETACHED = 1500, 0
MOTION_MS = {FORWARD: 200, LEFT: 200, RIGHT: 200, BACKWARD: 600}
PULSES = {FORWARD: (1700, 1300), LEFT: (1700, 1700), RIGHT: (1300, 1300), BACKWARD: (1300, 1700)}


class Sensors:
    """What the robot measured: per ray the distance (mm, or NO_ECHO / OUT_OF_RANGE) and when (ms, None = never)."""

    def __init__(self, distance_mm=(), measured_ms=(), whiskers: int = 0):
        self.distance_mm, self.measured_ms, self.whiskers = list(distance_mm), list(measured_ms), whiskers


class RobotCore:
    """The motor controller's state machine; time is passed in as milliseconds."""

    def __init__(self, watchdog_ms: int = WATCHDOG_MS):
        self.watchdog_ms = watchdog_ms or WATCHDOG_MS
        self.code = 0  # the running motion 1 ... 5, or 0 when detached
        self.moving = False
        self.motion_end = 0
        self.last_command = 0
        self.fed = False
        self.have_seq = False
        self.last_seq = 0  # the last COMMAND's seq: a retransmission of it is never run again
        self.tx_seq = 0
        self.rejected = 0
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

    def on_body(self, body: bytes, now: int, sensors: Sensors):
        """``(reply_body or None, refusal reason or None, tripped)`` for one received body."""
        tripped = self.tick(now)
        try:
            frame = frames.unpack_body(body)
            if frame.type not in (frames.COMMAND, frames.SENSE):
                raise frames.FrameError("type", "a robot receives COMMAND and SENSE only")
        except frames.FrameError as exc:
            self.rejected = (self.rejected + 1) & 0xFFFF
            return None, exc.reason, tripped
        seq = frame.seq
        if frame.type == frames.COMMAND:
            code, ttl = frames.parse_command(frame.payload)
            if self.have_seq and seq == self.last_seq:
                self.last_command = now  # a retransmission is still a sign of life
                status = frames.DUPLICATE
            else:
                status = self.run(code, ttl, now)
                self.have_seq = True
                self.last_seq = seq
            reply = frames.pack_body(frames.ACK, self.tx_seq, frames.ack_payload(seq, status))
            self.tx_seq = (self.tx_seq + 1) & 0xFFFF
            return reply, None, tripped
        flags = ((frames.FLAG_MOVING if self.moving else 0) | (frames.FLAG_WATCHDOG if self.watchdog_latched else 0)
                 | (frames.FLAG_DETACHED if self.code == 0 else 0))
        self.watchdog_latched = False
        rays = []
        for distance, measured in list(zip(sensors.distance_mm, sensors.measured_ms))[:frames.MAX_RAYS]:
            age = 0xFFFF if measured is None else min(now - measured, 0xFFFF)
            rays.append((distance, age))
        payload = frames.readings_payload(seq, flags, sensors.whiskers, self.rejected, rays)
        reply = frames.pack_body(frames.READINGS, self.tx_seq, payload)
        self.tx_seq = (self.tx_seq + 1) & 0xFFFF
        return reply, None, tripped
