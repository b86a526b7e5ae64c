"""The emulated robot: the firmware's rules (:class:`~.firmware.RobotCore`) moving the simulated car.

A motion the firmware runs moves the car at once (the emulator is faster than
real time): forward, left and right are one step of the
``tdlab/CollisionAvoidance-v0`` kernel (turn ±``turn``°, then ``speed`` px);
backward moves ``3 · speed`` px back (the thesis' backward motion lasts three
times as long); "nothing" and a stop do not move it.  The rays are the
kernel's own ray casts, reported in millimetres (``units_per_metre`` arena px
per metre), each with the time it was measured; the whiskers close while the
car's footprint touches a wall or leaves the arena.  The watchdog runs on the
real clock.

Fault injection (see :mod:`.serve` for the serial ones): ``stuck_after``
freezes ray 1 after that many executed commands: it keeps its last value and
its measurement time, so its age grows, as a sensor that stopped measuring.
"""

from __future__ import annotations

import math
import os
import time

import numpy as np

from tdlab.device import frames
from tdlab.emulator.firmware import BACKWARD, FORWARD, LEFT, RIGHT, RobotCore, Sensors
from tdlab.envs import robot as kernel
from tdlab.envs.arena import inside, load_arena, overlaps

ACTION_OF_CODE = {FORWARD: 0, LEFT: 1, RIGHT: 2}


class EmulatedRobot:
    """The robot behind a link: ``receive(body)`` returns the reply body (or None), as the firmware would."""

    def __init__(self, map_file=None, rays=kernel.THESIS_RAYS, start=None, units_per_metre: float = 100.0,
                 watchdog_ms: int = 500, stuck_after=None, clock=None, on_event=None):
        self.arena = load_arena(map_file)
        self.params = kernel.make_params(self.arena, rays=list(rays))
        self.n_rays = len(rays)
        start = self.arena.start if start is None else start
        self.state = np.array([float(start[0]), float(start[1]), float(start[2])])
        self.mm_per_unit = 1000.0 / units_per_metre
        self.angles = [float(a) for a in rays]
        # A random first session number: a restarted emulator, like a reset Uno reading its EEPROM, never
        # hands out the number of a session that came before.
        self.core = RobotCore(watchdog_ms, first_session=int.from_bytes(os.urandom(2), "big"))
        self.stuck_after = stuck_after
        self.executed = 0
        self._t0 = time.monotonic()
        self.clock = clock or (lambda: int((time.monotonic() - self._t0) * 1000))
        self.on_event = on_event or (lambda event, **fields: None)
        self._frozen = None
        self.reached_target = False
        self.contact = self._touching()
        # Load the compiled kernels now, not on the first frame (that would take longer than an ack timeout).
        kernel.step(self.params, self.state.copy(), 0)
        kernel.arrived(self.params, self.state)
        self.sensors(0)

    # ------------------------------------------------------------------ the arena

    def _touching(self) -> bool:
        rect = self.arena.car_rect(self.state[0], self.state[1])
        return not inside(rect, self.arena.width, self.arena.height) or any(overlaps(rect, w)
                                                                            for w in self.arena.walls)

    def _move(self, code: int) -> None:
        if code in ACTION_OF_CODE:
            kernel.step(self.params, self.state, ACTION_OF_CODE[code])
        elif code == BACKWARD:
            theta = math.radians(self.state[2])
            back = 3 * self.params[kernel.P_SPEED]
            self.state[0] -= back * -math.sin(theta)
            self.state[1] -= back * -math.cos(theta)
        contact = self._touching()
        if contact and not self.contact:
            self.on_event("contact", pose=self.pose())
        self.contact = contact
        if not self.reached_target and kernel.arrived(self.params, self.state):
            self.reached_target = True
            self.on_event("target", pose=self.pose())

    def pose(self) -> list:
        return [round(float(v), 6) for v in self.state]

    def sensors(self, now: int) -> Sensors:
        distances = [int(round(kernel.ray_distance(self.params, self.state[0], self.state[1],
                                                   self.state[2] + self.params[kernel.P_RAYS + i]) * self.mm_per_unit))
                     for i in range(self.n_rays)]
        measured = [now] * self.n_rays
        if self.stuck_after is not None and self.executed >= self.stuck_after:
            if self._frozen is None:
                self._frozen = (distances[0], now)
                self.on_event("sensor-stuck", ray=1, distance_mm=distances[0])
            distances[0], measured[0] = self._frozen
        return Sensors(distances, measured, 3 if self.contact else 0, angles=self.angles)

    # ------------------------------------------------------------------ the firmware

    def tick(self) -> None:
        if self.core.tick(self.clock()):
            self.on_event("watchdog-stop", after_ms=self.core.watchdog_ms, pose=self.pose())

    def receive(self, body: bytes):
        """Handle one body; the reply body, or None for a refused frame (counted by the core)."""
        now = self.clock()
        frame_type = body[1] if len(body) > 1 else None
        sensors = self.sensors(now) if frame_type in (frames.SENSE, frames.HELLO) else Sensors()
        reply, reason, tripped = self.core.on_body(body, now, sensors)
        if tripped:
            self.on_event("watchdog-stop", after_ms=self.core.watchdog_ms, pose=self.pose())
        if reply is None:
            self.on_event("rejected", reason=reason, rejected=self.core.rejected)
            return None
        answer = frames.unpack_body(reply)
        if answer.type == frames.ACK:
            seq, status = frames.parse_ack(answer.payload)
            code, ttl = frames.parse_command(frames.unpack_body(body).payload)
            if status == frames.ACCEPTED:
                self.executed += 1
                if self.core.moving:
                    self._move(code)
            self.on_event("command", seq=seq, code=code, ttl_ms=ttl, status=frames.ACK_STATUS[status],
                          pose=self.pose(), whiskers=3 if self.contact else 0)
        elif answer.type == frames.WELCOME:
            self.on_event("session", session=answer.session, angles=frames.parse_welcome(answer.payload).angles)
        else:
            readings = frames.parse_readings(answer.payload)
            self.on_event("sense", seq=readings.acked_seq, rays=readings.rays, whiskers=readings.whiskers,
                          flags=readings.flags)
        return reply

    def receive_code(self, code: int) -> None:
        """The thesis' one-byte I²C command (no reply)."""
        self.core.on_code(code, self.clock())
        self.executed += 1
        if self.core.moving:
            self._move(code)
        self.on_event("code", code=code, pose=self.pose())
