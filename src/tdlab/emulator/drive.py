"""``tdlab drive``: the device's drive loop with what only an installed tdlab has.

The drive loop (:func:`tdlab.device.drive.main`) is standard library only, so
that ``runtime.py`` and ``device/`` alone drive a robot.  Here tdlab hands it
three things it cannot import itself: the policy reader
(:class:`tdlab.runtime.Policy`), the in-process sim robot (``--robot sim``,
:mod:`tdlab.emulator.sim_link`) and a reader of YAML configurations (tdlab's
bounded safe loader).
"""

from __future__ import annotations

from tdlab.device import drive as device_drive
from tdlab.device.config import ConfigError
from tdlab.runtime import Policy


def read_yaml_config(text: str, source: str):
    """Plain data of a YAML robot configuration (safe and bounded, as a study); ConfigError naming what is wrong."""
    from tdlab.errors import UserError
    from tdlab.reading import STUDY_LIMITS, load_yaml

    try:
        return load_yaml(text, "--config " + source, STUDY_LIMITS)
    except UserError as exc:
        raise ConfigError(str(exc)) from None


def open_sim(config, where: dict, map_file=None):
    """``--robot sim``: the emulated robot (loaded only when chosen: it brings numpy and the arena's kernel)."""
    from tdlab.emulator.sim_link import SimLink

    return SimLink(config, map_file=map_file)


def main(argv=None, prog: str = "tdlab drive") -> int:
    """``tdlab drive POLICY.json --robot ROBOT ...``: the exit status (see :mod:`tdlab.device.drive`)."""
    return device_drive.main(argv, prog, load_policy=Policy.load, links={"sim": open_sim},
                             read_yaml=read_yaml_config)
