"""The ``--robot sim`` link: tdlab's emulated robot in the drive's own process, through the device's framed link.

The device side (``tdlab/device``) has only the standard library and knows no
emulator; ``tdlab drive`` (:mod:`tdlab.emulator.drive`) hands this link to its
drive loop (:func:`tdlab.emulator.drive.open_sim`).  On a robot that has only ``runtime.py`` and ``device/`` there is
no sim.
"""

from __future__ import annotations

from tdlab.device import frames
from tdlab.device.config import ConfigError
from tdlab.device.links import FramedLink
from tdlab.emulator.robot import EmulatedRobot


class SimLink(FramedLink):
    """The tdlab arena standing in for the robot, in this process (``--robot sim``).

    Frames go through the same firmware model as the emulated robot
    (``tdlab.emulator``), without a serial line: no bytes are lost.
    """

    name = "sim"

    def __init__(self, config, map_file=None):
        super().__init__(config.ack_timeout_ms, config.retries, config.stop_code)
        self.robot = EmulatedRobot(map_file=map_file, rays=config.rays, start=config.start,
                                   units_per_metre=config.units_per_metre, watchdog_ms=int(config.watchdog_ms))
        arena = self.robot.arena
        for key, mine, theirs in (("target", config.target, arena.target),
                                  ("target_point", config.target_point, arena.target_point),
                                  ("car", config.car, arena.car)):
            if [float(v) for v in mine] != [float(v) for v in theirs]:
                raise ConfigError("config.arena.{}: {} is not the sim map's {} {}; give the map's values".format(
                    key, mine, key, list(theirs)))
        if self.robot.contact:
            raise ConfigError("config.arena.start: the car at {} touches a wall of the sim map".format(config.start))
        self._reply = None

    def _send(self, body: bytes) -> None:
        self._reply = self.robot.receive(body)

    def _answers(self, deadline: float):
        reply, self._reply = self._reply, None
        if reply is not None:
            yield frames.unpack_body(reply)

