"""The robot's senses: range readings and whiskers, each either a number or a named fault.

Standard library only; gpiozero is imported when ``sensors.source: gpio``.
A reading is *never* silently a number: no echo, beyond the sensor's range,
or older than ``max_age_ms`` (default the loop period) makes it a fault, and a
step with a faulty reading does not act on it (see :mod:`.drive`).

Sources:

* :class:`LinkSensors`: the distances and whiskers of the robot's READINGS
  frame (distance in mm, each with its age).
* :class:`GpioSensors`: HC-SR04 ultrasonic sensors through gpiozero's
  ``DistanceSensor`` (gpiozero pulses them one after another, under one lock,
  so that they do not hear each other's echoes) and whiskers through
  ``Button`` (a contact that closes to ground; the internal pull-up holds the
  pin high while it is open).
"""

from __future__ import annotations

import time

from . import frames

NO_ECHO = "no echo"
BEYOND_RANGE = "beyond range"
STALE = "stale"


class Sensed:
    """One step's readings: ``rays`` (arena units, or None where ``faults`` names why), ``whiskers``."""

    __slots__ = ("rays", "faults", "whiskers", "raw")

    def __init__(self, rays, faults, whiskers, raw):
        self.rays, self.faults, self.whiskers, self.raw = rays, faults, whiskers, raw

    @property
    def faulty(self) -> bool:
        return any(f is not None for f in self.faults)

    @property
    def contact(self) -> bool:
        return any(self.whiskers)


def to_units(distance_m: float, units_per_metre: float, ray_range: float) -> float:
    """A distance in metres in arena units, clipped to the policy's ray range (a ray reads its range when clear)."""
    return min(distance_m * units_per_metre, ray_range)


class LinkSensors:
    """Readings from the robot's READINGS frames (``link.sense()``)."""

    def __init__(self, link, n_rays: int, units_per_metre: float, ray_range: float, max_age_ms: float):
        self.link, self.n_rays = link, n_rays
        self.units_per_metre, self.ray_range, self.max_age_ms = units_per_metre, ray_range, max_age_ms
        self.robot_rejected = 0
        self.watchdog_reports = 0

    def read(self) -> Sensed:
        readings = self.link.sense()
        self.robot_rejected = readings.rejected
        if readings.flags & frames.FLAG_WATCHDOG:
            self.watchdog_reports += 1
        rays, faults = [], []
        for i in range(self.n_rays):
            if i >= len(readings.rays):
                rays.append(None)
                faults.append("missing (the robot sent {} rays)".format(len(readings.rays)))
                continue
            distance_mm, age_ms = readings.rays[i]
            if distance_mm == frames.NO_ECHO:
                rays.append(None)
                faults.append(NO_ECHO)
            elif distance_mm == frames.OUT_OF_RANGE:
                rays.append(None)
                faults.append(BEYOND_RANGE)
            elif age_ms > self.max_age_ms:
                rays.append(None)
                faults.append("{} ({} ms old)".format(STALE, age_ms) if age_ms != frames.AGE_UNKNOWN
                              else "{} (never measured)".format(STALE))
            else:
                # mm × units/m / 1000: exact for whole units when the scale is a whole number
                rays.append(min(distance_mm * self.units_per_metre / 1000.0, self.ray_range))
                faults.append(None)
        whiskers = [bool(readings.whiskers & 1), bool(readings.whiskers & 2)]
        raw = {"distance_mm": [d for d, _ in readings.rays], "age_ms": [a for _, a in readings.rays],
               "whiskers": readings.whiskers, "flags": readings.flags, "robot_rejected": readings.rejected}
        return Sensed(rays, faults, whiskers, raw)

    def close(self) -> None:
        pass


class GpioSensors:
    """HC-SR04s and whiskers on the Raspberry Pi's GPIO pins (gpiozero; ``pin_factory`` for tests)."""

    def __init__(self, ultrasonic_pins, whisker_pins, max_distance_m: float, units_per_metre: float,
                 ray_range: float, max_age_ms: float, pin_factory=None, gpiozero=None):
        from .links import require

        gpiozero = gpiozero or require("gpiozero", "gpiozero", "gpio sensors")
        self.units_per_metre, self.ray_range, self.max_age_ms = units_per_metre, ray_range, max_age_ms
        self.max_distance_m = max_distance_m
        timed = _timed_distance_sensor(gpiozero.DistanceSensor)
        self.rays, self.whiskers = [], []
        try:
            for trigger, echo in ultrasonic_pins:
                # queue_len=1: the latest measurement itself, not a median of older ones (its age is known).
                self.rays.append(timed(echo=echo, trigger=trigger, max_distance=max_distance_m, queue_len=1,
                                       partial=True, pin_factory=pin_factory))
            for pin in whisker_pins:
                self.whiskers.append(gpiozero.Button(pin, pull_up=True, bounce_time=None, pin_factory=pin_factory))
        except Exception:
            self.close()
            raise

    def read(self) -> Sensed:
        now = time.monotonic()
        rays, faults, raw_m, ages = [], [], [], []
        for sensor in self.rays:
            value, measured_at, last_failed = sensor.tdlab_latest
            age_ms = None if measured_at is None else (now - measured_at) * 1000.0
            ages.append(None if age_ms is None else round(age_ms, 1))
            raw_m.append(None if value is None else value * self.max_distance_m)
            if value is None or age_ms is None:
                rays.append(None)
                faults.append(NO_ECHO if last_failed else "{} (never measured)".format(STALE))
            elif age_ms > self.max_age_ms:
                rays.append(None)
                faults.append("{} ({:.0f} ms old{})".format(STALE, age_ms, ", no echo since" if last_failed else ""))
            elif value >= 1.0:
                rays.append(None)
                faults.append(BEYOND_RANGE)
            else:
                rays.append(to_units(value * self.max_distance_m, self.units_per_metre, self.ray_range))
                faults.append(None)
        whiskers = [bool(button.is_pressed) for button in self.whiskers]
        return Sensed(rays, faults, whiskers, {"distance_m": raw_m, "age_ms": ages, "whiskers": whiskers})

    def close(self) -> None:
        for device in self.rays + self.whiskers:
            try:
                device.close()
            except Exception:  # noqa: BLE001
                pass


def _timed_distance_sensor(DistanceSensor):
    """A ``DistanceSensor`` that remembers its latest measurement and when it was made.

    gpiozero's own ``value`` keeps the last good reading when an echo is lost
    (it ignores failed reads), so that value alone could be stale without
    anyone knowing; this subclass records the time of each good read and
    whether the latest attempt failed.
    """

    class TimedDistanceSensor(DistanceSensor):
        def __init__(self, *args, **kwargs):
            self.tdlab_latest = (None, None, False)
            super().__init__(*args, **kwargs)

        def _read(self):
            if getattr(self, "_trigger", None) is None:
                # Closed: gpiozero's close() drops the trigger pin before it stops the thread that fills the
                # readings' queue, which may read once more; a failed read (None) is what that queue ignores.
                return None
            value = super()._read()
            latest = self.tdlab_latest
            if value is None:
                self.tdlab_latest = (latest[0], latest[1], True)
            else:
                self.tdlab_latest = (value, time.monotonic(), False)
            return value

    return TimedDistanceSensor
