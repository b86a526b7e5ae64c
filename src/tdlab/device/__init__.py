"""The robot side of tdlab: a fail-safe drive loop that runs on the robot's own computer.

Standard library only (Python 3.8+), like :mod:`tdlab.runtime`, lazy imports
included (``tests/test_layers.py``); the hardware
libraries (pyserial, smbus2, gpiozero) are imported only by the backend that
needs them.  To run it on a Raspberry Pi, copy ``runtime.py`` and this folder
side by side (nothing else of tdlab)::

    robot/
      runtime.py            src/tdlab/runtime.py
      device/               src/tdlab/device/ (all its .py files)
      policy.json           written by `tdlab export`

then ``python3 runtime.py drive policy.json --robot i2c:1:0x04 --config robot.json``.

Modules: :mod:`.frames` (the framed protocol, byte by byte), :mod:`.links`
(serial, I²C; the in-process sim is :mod:`tdlab.emulator.sim_link`), :mod:`.sensors` (rays and whiskers, faults),
:mod:`.pose` (dead reckoning, external pose), :mod:`.config` (every key of the
robot's configuration), :mod:`.steplog` (the JSON-lines step log),
:mod:`.drive` (the loop and its command line).  Guide: docs/robot-hardware.md.
"""
