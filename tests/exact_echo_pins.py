"""gpiozero mock pins for HC-SR04 tests: an echo whose edges carry the times its trigger meant.

On a loaded machine the mock trigger's thread reaches its echo late, so the
measured distance would depend on the load; these pins stamp the edges with
the times the trigger meant, so a sensor reads the distance it was given.
"""

from __future__ import annotations

import time


def exact_echo_pins() -> tuple[type, type]:
    """``(ExactEchoPin, ExactTriggerPin)``, subclasses of gpiozero's ``MockPin`` and ``MockTriggerPin``."""
    from gpiozero.pins.mock import MockPin, MockTriggerPin

    class ExactEchoPin(MockPin):
        """An echo pin whose edges carry the times its trigger meant, not when a loaded machine got there."""

        next_ticks = None

        def _change_state(self, value):
            changed = super()._change_state(value)
            if changed and self.next_ticks is not None:
                self._last_change = self.next_ticks
            return changed

    class ExactTriggerPin(MockTriggerPin):
        def _echo(self):
            time.sleep(0.001)
            t = time.monotonic()
            self.echo_pin.next_ticks = t
            self.echo_pin.drive_high()
            self.echo_pin.next_ticks = t + self.echo_time
            self.echo_pin.drive_low()

    return ExactEchoPin, ExactTriggerPin
