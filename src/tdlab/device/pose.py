"""Where the robot is: dead reckoning from the commanded motions, or an external pose feed.

Standard library only.  The policy's last two inputs are the distance and the
angle from the robot to the arena's target point, so the drive loop needs a
pose ``(x, y, heading)`` in arena coordinates (y grows downwards; heading in
degrees, 0 = up, + = left):

* :class:`DeadReckoning` applies each commanded action's calibrated turn, then
  its advance, exactly as the simulated arena moves the car (turn, then move by
  ``advance · (−sin h, −cos h)``).  It drifts on a real floor; calibrate the
  per-action ``advance`` and ``turn`` (docs/robot-hardware.md).
* :class:`ExternalPose` reads one JSON object per line, ``{"x": …, "y": …,
  "heading": …}``, from a named pipe (FIFO) or a file that another program
  (e.g. a camera tracker) appends to; the newest line wins, and a pose older
  than ``max_age_ms`` is a fault.
"""

from __future__ import annotations

import json
import math
import os
import stat
import struct
import time


class PoseError(RuntimeError):
    """No usable pose (a stale or malformed external pose); a fault of the step."""


def float32(value: float) -> float:
    """``value`` rounded to float32, as the simulated arena hands its observations to the agent."""
    return struct.unpack("f", struct.pack("f", value))[0]


def observation(rays, pose, target_point) -> list:
    """``[ray_1 … ray_n, distance, angle]`` as in ``tdlab/CollisionAvoidance-v0`` (float32-rounded)."""
    dx, dy = pose[0] - target_point[0], pose[1] - target_point[1]
    values = list(rays) + [math.sqrt(dx * dx + dy * dy), math.degrees(math.atan2(dx, dy))]
    return [float32(v) for v in values]


def arrived(pose, car, target) -> bool:
    """Whether the car's footprint (axis-aligned, centred on the pose) overlaps the target zone."""
    w, h = car
    x, y = pose[0] - w / 2, pose[1] - h / 2
    return x < target[0] + target[2] and target[0] < x + w and y < target[1] + target[3] and target[1] < y + h


class DeadReckoning:
    """The pose integrated from commanded actions: ``moves[name] = (advance, turn)``."""

    source = "dead_reckoning"

    def __init__(self, start, moves: dict):
        self.x, self.y, self.heading = (float(v) for v in start)
        self.moves = dict(moves)

    def current(self):
        return (self.x, self.y, self.heading)

    def commanded(self, action_name: str) -> None:
        """Apply a command the robot acknowledged: turn first, then advance along the new heading."""
        advance, turn = self.moves[action_name]
        self.heading += turn
        theta = math.radians(self.heading)
        self.x += advance * -math.sin(theta)
        self.y += advance * -math.cos(theta)

    def close(self) -> None:
        pass


class ExternalPose:
    """The newest pose of a JSON-lines feed (a FIFO or a growing file), read without blocking."""

    source = "external"

    def __init__(self, path: str, max_age_ms: float, clock=time.monotonic):
        self.path, self.max_age_ms, self.clock = path, max_age_ms, clock
        try:
            is_fifo = stat.S_ISFIFO(os.stat(path).st_mode)
            # O_NONBLOCK: opening a FIFO without a writer yet, and reading it, never blocks the loop.
            self._fd = os.open(path, os.O_RDONLY | (os.O_NONBLOCK if is_fifo else 0))
        except OSError as exc:
            raise PoseError("pose feed {}: cannot open it ({})".format(path, exc.strerror or exc)) from None
        self._is_fifo = is_fifo
        self._buffer = b""
        self._pose = None
        self._received_at = None
        self.lines = 0
        self.bad_lines = 0

    def _drain(self) -> None:
        while True:
            try:
                chunk = os.read(self._fd, 65536)
            except BlockingIOError:
                return
            except OSError as exc:
                raise PoseError("pose feed {}: cannot read it ({})".format(self.path, exc.strerror or exc)) from None
            if not chunk:
                return
            self._buffer += chunk
            *lines, self._buffer = self._buffer.split(b"\n")
            for line in lines:
                if line.strip():
                    self._accept(line)

    def _accept(self, line: bytes) -> None:
        self.lines += 1
        try:
            data = json.loads(line.decode("utf-8"))
            pose = tuple(float(data[k]) for k in ("x", "y", "heading"))
            if not all(math.isfinite(v) for v in pose):
                raise ValueError("not finite")
        except (ValueError, KeyError, TypeError, UnicodeDecodeError, AttributeError):
            self.bad_lines += 1
            return
        self._pose, self._received_at = pose, self.clock()

    def current(self):
        self._drain()
        if self._pose is None:
            raise PoseError("pose feed {}: no pose received yet".format(self.path))
        age_ms = (self.clock() - self._received_at) * 1000.0
        if age_ms > self.max_age_ms:
            raise PoseError("pose feed {}: the newest pose is {:.0f} ms old (max {:g})".format(
                self.path, age_ms, self.max_age_ms))
        return self._pose

    def commanded(self, action_name: str) -> None:
        pass

    def close(self) -> None:
        try:
            os.close(self._fd)
        except OSError:
            pass
