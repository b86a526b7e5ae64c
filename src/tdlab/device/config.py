"""The robot's configuration file (``--config ROBOT.json``, or ``.yaml`` through ``tdlab drive``): every key, checked.

Standard library only: the device reads JSON; a YAML file is read by the
reader that ``tdlab drive`` hands to :func:`load_config` (tdlab's bounded
safe loader), so YAML needs tdlab installed, JSON nothing.  Every key is
optional; the defaults are the thesis robot on the thesis arena.  Units: arena units (the policy's px), degrees, ms.

    arena:
      start: [700, 500, 0]        # x, y, heading (degrees, 0 = up, + = left) where the robot starts
      target: [10, 10, 190, 190]  # the target zone [x, y, width, height]: reaching it ends the drive (exit 0, or 9
                                  # when only dead reckoning says so)
      target_point: [60, 60]      # what the policy's distance and angle inputs refer to
      car: [35, 35]               # the robot's footprint (width, height) for the arrival test
    motion:
      codes: {forward: 1, left: 2, right: 3}   # policy action name -> command byte
      hold_code: 5                # "nothing": sent on a step whose readings are faulty
      stop_code: 0                # stops and detaches the servos (any byte other than 1-5)
      motion_ms: 200              # how long one motion lasts; the default --rate is 1000 / motion_ms
    dead_reckoning:               # per action: turn first (degrees), then advance (arena units)
      forward: {advance: 5, turn: 0}
      left: {advance: 5, turn: 10}
      right: {advance: 5, turn: -10}
    pose:
      source: dead_reckoning      # or external: one JSON line per pose on a pipe or file
      external: /tmp/tdlab-pose   # the pipe (FIFO) or file for source: external
      max_age_ms: null            # an external pose older than this is a fault (default: the loop period)
    sensors:
      source: auto                # gpio with one-byte I2C (no replies), link otherwise; or link, gpio
                                  # link: readings in the READINGS frames; gpio: HC-SR04s and whiskers on the Pi
      rays: [-90, -45, 0, 45, 90] # sensor angles (degrees, + = left), one per policy ray, in the policy's order
                                  # (the thesis robot's five sensors, right to left; preset robot-thesis-hardware)
      ray_range: 300              # the policy's ray range; nearer than the sensor's limit but farther reads as this
      units_per_metre: 100        # arena units per metre of floor
      max_age_ms: null            # a reading older than this is a fault (default: the loop period)
      max_faults: 3               # this many faulty steps in a row end the drive with a safe stop (exit 6)
      gpio:                       # one {trigger, echo} per ray, in the rays' order (BCM pin numbers)
        ultrasonic: [{trigger: 23, echo: 24}, {trigger: 25, echo: 16}, {trigger: 27, echo: 22},
                     {trigger: 5, echo: 6}, {trigger: 13, echo: 19}]
        max_distance_m: 4.0       # farther than this = no echo (a fault)
        whiskers: [17, 26]        # BCM pins of the whisker contacts (closed = pressed, to ground)
    link:
      ack_timeout_ms: 50          # wait this long for an answer, then send again ...
      retries: 3                  # ... this many times, then stop safely (exit 5)
      watchdog_ms: 500            # the firmware's watchdog; retries must fit inside it
      ttl_ms: null                # a command's time-to-live (default: twice the loop period)
      startup_ms: 3000            # wait this long for the robot's first answer (an Uno reboots when its port opens)
      i2c_mode: byte              # byte: the thesis' one-byte codes; framed: frames with crc
"""

from __future__ import annotations

import json
import math
import os

POSE_SOURCES = ("dead_reckoning", "external")
SENSOR_SOURCES = ("auto", "link", "gpio")
#: The thesis robot's five ultrasonic sensors (degrees, + = left), right to left: what its hardware measures.
THESIS_HARDWARE_RAYS = [-90.0, -45.0, 0.0, 45.0, 90.0]
I2C_MODES = ("byte", "framed")


class ConfigError(ValueError):
    """A bad configuration value; the message names the key."""


def _defaults() -> dict:
    return {
        "arena": {"start": [700.0, 500.0, 0.0], "target": [10.0, 10.0, 190.0, 190.0], "target_point": [60.0, 60.0],
                  "car": [35.0, 35.0]},
        "motion": {"codes": {"forward": 1, "left": 2, "right": 3}, "hold_code": 5, "stop_code": 0, "motion_ms": 200},
        "dead_reckoning": {"forward": {"advance": 5.0, "turn": 0.0}, "left": {"advance": 5.0, "turn": 10.0},
                           "right": {"advance": 5.0, "turn": -10.0}},
        "pose": {"source": "dead_reckoning", "external": None, "max_age_ms": None},
        "sensors": {"source": "auto", "rays": list(THESIS_HARDWARE_RAYS), "ray_range": 300.0,
                    "units_per_metre": 100.0, "max_age_ms": None, "max_faults": 3,
                    "gpio": {"ultrasonic": [{"trigger": 23, "echo": 24}, {"trigger": 25, "echo": 16},
                                            {"trigger": 27, "echo": 22}, {"trigger": 5, "echo": 6},
                                            {"trigger": 13, "echo": 19}],
                             "max_distance_m": 4.0, "whiskers": [17, 26]}},
        "link": {"ack_timeout_ms": 50, "retries": 3, "watchdog_ms": 500, "ttl_ms": None, "i2c_mode": "byte",
                 "startup_ms": 3000},
    }


def _describe(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _number(value, key: str, minimum=None, positive=False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError("{}: needs a finite number (got {})".format(key, _describe(value)))
    if positive and value <= 0:
        raise ConfigError("{}: must be > 0 (got {})".format(key, value))
    if minimum is not None and value < minimum:
        raise ConfigError("{}: must be at least {} (got {})".format(key, minimum, value))
    return float(value)


def _integer(value, key: str, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError("{}: needs an integer (got {})".format(key, _describe(value)))
    if not low <= value <= high:
        raise ConfigError("{}: must be between {} and {} (got {})".format(key, low, high, value))
    return value


def _numbers(value, key: str, length: int) -> list:
    if not isinstance(value, (list, tuple)) or len(value) != length:
        raise ConfigError("{}: needs a list of {} numbers (got {})".format(key, length, _describe(value)))
    return [_number(v, "{}[{}]".format(key, i)) for i, v in enumerate(value)]


def _choice(value, key: str, choices) -> str:
    if value not in choices:
        raise ConfigError("{}: must be one of {} (got {})".format(key, ", ".join(choices), _describe(value)))
    return value


def _optional_ms(value, key: str):
    return None if value is None else _number(value, key, positive=True)


def _merge(defaults: dict, given, where: str) -> dict:
    """``defaults`` updated with ``given``, refusing keys that ``defaults`` does not have."""
    if not isinstance(given, dict):
        raise ConfigError("{}: needs a mapping (got {})".format(where, _describe(given)))
    result = dict(defaults)
    for key, value in given.items():
        inner = "{}.{}".format(where, key)
        if key not in defaults:
            raise ConfigError("{}: unknown key (known: {})".format(inner, ", ".join(sorted(defaults))))
        if inner in _OPEN_MAPPINGS:  # users add their own actions: given entries replace or extend the defaults
            if not isinstance(value, dict):
                raise ConfigError("{}: needs a mapping (got {})".format(inner, _describe(value)))
            result[key] = dict(defaults[key])
            result[key].update((str(k), v) for k, v in value.items())
        elif isinstance(defaults[key], dict) and inner != "config.sensors.gpio":
            result[key] = _merge(defaults[key], value, inner)
        else:
            result[key] = value
    return result


#: Mappings keyed by action name, where a file may add keys.
_OPEN_MAPPINGS = ("config.motion.codes", "config.dead_reckoning")


class RobotConfig:
    """A checked configuration: the sections as attributes (dicts of checked values)."""

    def __init__(self, data: dict = None, source: str = "config"):
        merged = _merge(_defaults(), data or {}, "config")
        self.source = source
        a = merged["arena"]
        self.start = _numbers(a["start"], "config.arena.start", 3)
        self.target = _numbers(a["target"], "config.arena.target", 4)
        if self.target[2] <= 0 or self.target[3] <= 0:
            raise ConfigError("config.arena.target: width and height must be > 0 (got {})".format(self.target))
        self.target_point = _numbers(a["target_point"], "config.arena.target_point", 2)
        self.car = _numbers(a["car"], "config.arena.car", 2)
        if self.car[0] <= 0 or self.car[1] <= 0:
            raise ConfigError("config.arena.car: width and height must be > 0 (got {})".format(self.car))

        m = merged["motion"]
        codes = m["codes"]
        if not isinstance(codes, dict) or not codes:
            raise ConfigError("config.motion.codes: needs a mapping action name -> command byte (got {})".format(
                _describe(codes)))
        self.codes = {str(k): _integer(v, "config.motion.codes.{}".format(k), 0, 255) for k, v in codes.items()}
        self.hold_code = _integer(m["hold_code"], "config.motion.hold_code", 0, 255)
        self.stop_code = _integer(m["stop_code"], "config.motion.stop_code", 0, 255)
        if 1 <= self.stop_code <= 5:
            raise ConfigError("config.motion.stop_code: 1-5 are motions; a stop is any other byte (got {})".format(
                self.stop_code))
        self.motion_ms = _number(m["motion_ms"], "config.motion.motion_ms", positive=True)

        dr = merged["dead_reckoning"]
        if not isinstance(dr, dict):
            raise ConfigError("config.dead_reckoning: needs a mapping action -> {{advance, turn}} (got {})".format(
                _describe(dr)))
        self.moves = {}
        for action, move in dr.items():
            where = "config.dead_reckoning.{}".format(action)
            move = _merge({"advance": 0.0, "turn": 0.0}, move, where)
            self.moves[str(action)] = (_number(move["advance"], where + ".advance"),
                                       _number(move["turn"], where + ".turn"))

        p = merged["pose"]
        self.pose_source = _choice(p["source"], "config.pose.source", POSE_SOURCES)
        self.pose_path = p["external"]
        if self.pose_source == "external" and not isinstance(self.pose_path, str):
            raise ConfigError("config.pose.external: pose.source is external, so give the path of the pose pipe "
                              "or file (got {})".format(_describe(self.pose_path)))
        self.pose_max_age_ms = _optional_ms(p["max_age_ms"], "config.pose.max_age_ms")

        s = merged["sensors"]
        self.sensor_source = _choice(s["source"], "config.sensors.source", SENSOR_SOURCES)
        rays = s["rays"]
        if not isinstance(rays, (list, tuple)) or not 1 <= len(rays) <= 8:
            raise ConfigError("config.sensors.rays: needs 1 to 8 angles in degrees (got {})".format(_describe(rays)))
        self.rays = [_number(v, "config.sensors.rays[{}]".format(i)) for i, v in enumerate(rays)]
        self.ray_range = _number(s["ray_range"], "config.sensors.ray_range", positive=True)
        self.units_per_metre = _number(s["units_per_metre"], "config.sensors.units_per_metre", positive=True)
        self.sensor_max_age_ms = _optional_ms(s["max_age_ms"], "config.sensors.max_age_ms")
        self.max_faults = _integer(s["max_faults"], "config.sensors.max_faults", 1, 10 ** 6)
        g = _merge(_defaults()["sensors"]["gpio"], s["gpio"], "config.sensors.gpio")
        ultrasonic = g["ultrasonic"]
        if not isinstance(ultrasonic, list):
            raise ConfigError("config.sensors.gpio.ultrasonic: needs a list of {{trigger, echo}} (got {})".format(
                _describe(ultrasonic)))
        self.ultrasonic = []
        for i, pins in enumerate(ultrasonic):
            where = "config.sensors.gpio.ultrasonic[{}]".format(i)
            if not isinstance(pins, dict) or set(pins) != {"trigger", "echo"}:
                raise ConfigError("{}: needs {{trigger: PIN, echo: PIN}} (got {})".format(where, _describe(pins)))
            self.ultrasonic.append((_integer(pins["trigger"], where + ".trigger", 0, 53),
                                    _integer(pins["echo"], where + ".echo", 0, 53)))
        self.max_distance_m = _number(g["max_distance_m"], "config.sensors.gpio.max_distance_m", positive=True)
        whiskers = g["whiskers"]
        if not isinstance(whiskers, list):
            raise ConfigError("config.sensors.gpio.whiskers: needs a list of pins (got {})".format(
                _describe(whiskers)))
        self.whisker_pins = [_integer(v, "config.sensors.gpio.whiskers[{}]".format(i), 0, 53)
                             for i, v in enumerate(whiskers)]
        if self.sensor_source == "gpio":
            self._check_gpio()

        k = merged["link"]
        self.ack_timeout_ms = _number(k["ack_timeout_ms"], "config.link.ack_timeout_ms", positive=True)
        self.retries = _integer(k["retries"], "config.link.retries", 0, 100)
        self.watchdog_ms = _number(k["watchdog_ms"], "config.link.watchdog_ms", positive=True)
        if self.ack_timeout_ms * (self.retries + 1) >= self.watchdog_ms:
            raise ConfigError("config.link.ack_timeout_ms: {:g} ms × {} tries = {:g} ms does not fit inside the "
                              "watchdog's {:g} ms (config.link.watchdog_ms); a dead link must be noticed before the "
                              "robot stops by itself".format(self.ack_timeout_ms, self.retries + 1,
                                                             self.ack_timeout_ms * (self.retries + 1),
                                                             self.watchdog_ms))
        self.ttl_ms = None if k["ttl_ms"] is None else _integer(k["ttl_ms"], "config.link.ttl_ms", 1, 0xFFFF)
        self.i2c_mode = _choice(k["i2c_mode"], "config.link.i2c_mode", I2C_MODES)
        self.startup_ms = _number(k["startup_ms"], "config.link.startup_ms", minimum=0)

    def _check_gpio(self) -> None:
        """Refuse GPIO sensors that cannot measure the policy's rays (count, pins used twice, range)."""
        if len(self.ultrasonic) != len(self.rays):
            raise ConfigError("config.sensors.gpio.ultrasonic: {} sensors for {} rays (sensors.rays); give one "
                              "{{trigger, echo}} per ray".format(len(self.ultrasonic), len(self.rays)))
        pins = [p for pair in self.ultrasonic for p in pair] + self.whisker_pins
        for pin in pins:
            if pins.count(pin) > 1:
                raise ConfigError("config.sensors.gpio: pin {} is used twice".format(pin))
        if self.ray_range * 1000.0 / self.units_per_metre > self.max_distance_m * 1000.0:
            raise ConfigError("config.sensors.gpio.max_distance_m: {} m is nearer than the policy's ray range "
                              "({} units = {} m)".format(self.max_distance_m, self.ray_range,
                                                         self.ray_range / self.units_per_metre))

    def resolve_sensors(self, robot_kind: str) -> str:
        """Fix ``sensor_source`` for the link ``robot_kind`` (sim, serial, i2c) and check it; returns it.

        ``auto`` (the default) is what the thesis robot does: with the one-byte
        I²C link, which has no replies, the sensors are on the Pi's GPIO; over
        any other link the robot sends its readings.  An explicit ``link`` or
        ``gpio`` stays as given.
        """
        if self.sensor_source == "auto":
            byte_i2c = robot_kind == "i2c" and self.i2c_mode == "byte"
            self.sensor_source = "gpio" if byte_i2c else "link"
            if self.sensor_source == "gpio":
                self._check_gpio()
        return self.sensor_source

    def check_policy(self, policy) -> None:
        """Refuse a configuration that does not fit the policy (rays, action names)."""
        n_rays = policy.obs_dim - 2
        if n_rays != len(self.rays):
            hint = (" (the default is the thesis robot's five sensors; a policy of robot-collision-avoidance "
                    "needs sensors.rays: [-60, 0, 60])" if self.rays == THESIS_HARDWARE_RAYS else "")
            raise ConfigError("config.sensors.rays: {} rays, but the policy observes {} rays{}; give the angles "
                              "it was trained with".format(len(self.rays), n_rays, hint))
        for name in policy.action_names:
            if name not in self.codes:
                raise ConfigError("config.motion.codes: no command byte for the policy's action {!r} (known: {})"
                                  .format(name, ", ".join(sorted(self.codes))))
            if self.pose_source == "dead_reckoning" and name not in self.moves:
                raise ConfigError("config.dead_reckoning: no motion for the policy's action {!r}".format(name))


def load_config(path=None, read_yaml=None) -> RobotConfig:
    """The defaults (``path`` None), or a JSON file; :class:`ConfigError` naming what is wrong.

    A ``.yaml``/``.yml`` file is read by ``read_yaml(text, source) -> data`` when
    the caller gives one (``tdlab drive`` does: tdlab reads YAML safely and
    bounded); the device side itself has only the standard library, so on the
    robot (``runtime.py drive``) the configuration is JSON.
    """
    if path is None:
        return RobotConfig()
    source = str(path)
    extension = os.path.splitext(source)[1].lower()
    if extension not in (".json", ".yaml", ".yml"):
        raise ConfigError("--config {}: needs a .json, .yaml or .yml file (got {!r})".format(source,
                                                                                          extension or "none"))
    if extension != ".json" and read_yaml is None:
        raise ConfigError("--config {}: the robot reads JSON (standard library only); write the same keys as "
                          "JSON (examples/robot/), or drive with tdlab drive, which reads YAML".format(source))
    try:
        with open(path, encoding="utf-8") as handle:
            text = handle.read()
    except OSError as exc:
        raise ConfigError("--config {}: cannot read it ({})".format(source, exc.strerror or exc)) from None
    except UnicodeDecodeError as exc:
        raise ConfigError("--config {}: not a text file ({})".format(source, exc.reason)) from None
    if extension == ".json":
        try:
            data = json.loads(text)
        except ValueError as exc:
            raise ConfigError("--config {}: not valid JSON ({})".format(source, exc)) from None
    else:
        data = read_yaml(text, source)
    if data is None:
        data = {}
    return RobotConfig(data, source)
