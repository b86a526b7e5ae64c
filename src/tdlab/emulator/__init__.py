"""An emulated robot for rehearsals and tests: the firmware's behaviour, backed by the simulated arena.

* :mod:`.firmware`: :class:`~.firmware.RobotCore`, the Python twin of
  ``firmware/tdlab_robot/tdlab_robot_core.h`` (watchdog, motions, duplicates,
  time-to-live, READINGS), checked against the compiled C by the tests.
* :mod:`.robot`: :class:`~.robot.EmulatedRobot`, that core driving the car of
  ``tdlab/CollisionAvoidance-v0`` (its kernel moves the car and casts the rays).
* :mod:`.serve`: ``tdlab emulate-robot``, the robot on a pseudo-terminal,
  with fault injection and an event log.
* :mod:`.sim_link`: ``--robot sim``, that robot in the drive's own process;
  :mod:`.drive`: ``tdlab drive``, the device's drive loop given tdlab's
  policy reader, the sim robot and a YAML reader (the device side, standard
  library only, imports none of them: this package imports it, not the reverse).
"""
