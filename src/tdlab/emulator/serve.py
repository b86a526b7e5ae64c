"""``tdlab emulate-robot``: the emulated robot on a pseudo-terminal, with faults to inject.

The first line on stdout is the device path of the terminal (e.g.
``/dev/pts/7``); open it with pyserial (any baud rate) and speak the framed
protocol of :mod:`tdlab.device.frames`.  The emulator runs until SIGINT or
SIGTERM.  Its log (``--log FILE``, JSON lines) records every event: every
command received (seq, code, ttl, status, the car's pose), every SENSE, every
refused frame and why, every watchdog stop, contacts, the target, injected
faults, and a last ``exit`` line with the counters.

Faults (``--fault``, repeatable):

* ``silent-after:N``: after N commands it neither reads nor answers (a dead
  link); its watchdog still runs, so the servos stop ``watchdog_ms`` later;
* ``corrupt:P``: each frame, in either direction, has one random bit flipped
  with probability P (the robot refuses and counts what it receives
  corrupted; the computer does the same with what it sends);
* ``sensor-stuck:N``: ray 1 freezes after N executed commands (its age grows).
"""

from __future__ import annotations

import json
import os
import pty
import random
import select
import signal
import sys
import time
import tty

from tdlab.device import frames
from tdlab.emulator.robot import EmulatedRobot
from tdlab.errors import UserError

FAULT_KINDS = ("silent-after", "corrupt", "sensor-stuck")


def parse_faults(specs) -> dict:
    """``["silent-after:5", "corrupt:0.1"]`` → ``{"silent-after": 5, "corrupt": 0.1}``; UserError naming a bad one."""
    faults = {}
    for spec in specs:
        kind, _, value = spec.partition(":")
        if kind not in FAULT_KINDS:
            raise UserError(f"--fault {spec}: the kind must be one of {', '.join(FAULT_KINDS)}")
        if kind in faults:
            raise UserError(f"--fault {spec}: {kind} is given twice")
        try:
            number = float(value) if kind == "corrupt" else int(value)
        except ValueError:
            raise UserError(f"--fault {spec}: {kind} needs {'a probability P' if kind == 'corrupt' else 'a count N'}"
                            f" (got {value!r})") from None
        if kind == "corrupt" and not 0.0 <= number <= 1.0:
            raise UserError(f"--fault {spec}: the probability must be between 0 and 1")
        if kind != "corrupt" and number < 0:
            raise UserError(f"--fault {spec}: the count must be at least 0")
        faults[kind] = number
    return faults


def parse_start(text: str):
    """``"X,Y,HEADING"`` → a tuple of three floats; UserError naming it."""
    parts = text.split(",")
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != 3 or not all(v == v and abs(v) != float("inf") for v in values):
        raise UserError(f"--start {text}: needs X,Y,HEADING (three numbers, e.g. 700,500,0)")
    return values


class EventLog:
    """JSON lines with the time since the emulator started, flushed as written (``path`` None: nowhere)."""

    def __init__(self, path=None):
        self._t0 = time.monotonic()
        self._file = None
        if path is not None:
            try:
                fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
            except FileExistsError:
                raise UserError(f"--log {path}: the file exists; choose another name") from None
            except OSError as exc:
                raise UserError(f"--log {path}: cannot create it ({exc.strerror or exc})") from None
            self._file = os.fdopen(fd, "w", encoding="utf-8")

    def __call__(self, event: str, **fields) -> None:
        if self._file is not None:
            record = {"t": round(time.monotonic() - self._t0, 6), "event": event, **fields}
            self._file.write(json.dumps(record, separators=(",", ":")) + "\n")
            self._file.flush()

    def close(self) -> None:
        if self._file is not None:
            self._file.close()


def _flip_bit(data: bytes, rng: random.Random) -> bytes:
    data = bytearray(data)
    i = rng.randrange(len(data) * 8)
    data[i // 8] ^= 1 << (i % 8)
    return bytes(data)


class _Stop(Exception):
    pass


def serve(robot: EmulatedRobot, faults: dict, log: EventLog, seed: int = 0, out=sys.stdout) -> dict:
    """Run the robot on a new pseudo-terminal until SIGINT/SIGTERM; returns the counters."""
    master, slave = pty.openpty()
    tty.setraw(master)
    tty.setraw(slave)  # no echo, no line editing: bytes pass unchanged
    rng = random.Random(seed)
    silent_after = faults.get("silent-after")
    corrupt = faults.get("corrupt", 0.0)
    counters = {"frames_in": 0, "frames_out": 0, "corrupted_in": 0, "corrupted_out": 0, "commands": 0,
                "ignored_bytes": 0}
    silent = False
    buffer = bytearray()

    def stop(signum, frame):
        raise _Stop()

    previous = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    path = os.ttyname(slave)
    log("start", device=path, faults=faults, pose=robot.pose(), watchdog_ms=robot.core.watchdog_ms)
    print(path, file=out, flush=True)
    try:
        while True:
            robot.tick()
            ready, _, _ = select.select([master], [], [], 0.002)
            if not ready:
                continue
            try:
                data = os.read(master, 4096)
            except OSError:  # the other side closed for good
                time.sleep(0.01)
                continue
            if silent:
                counters["ignored_bytes"] += len(data)
                continue
            for byte in data:
                if byte != frames.DELIMITER:
                    if len(buffer) < 4 * frames.MAX_BODY:
                        buffer.append(byte)
                    continue
                chunk = bytes(buffer)
                buffer.clear()
                if not chunk:
                    continue
                counters["frames_in"] += 1
                if corrupt and rng.random() < corrupt:
                    chunk = _flip_bit(chunk, rng)
                    counters["corrupted_in"] += 1
                    log("corrupted", direction="in")
                try:
                    body = frames.cobs_decode(chunk)
                except frames.FrameError as exc:
                    robot.core.rejected = (robot.core.rejected + 1) & 0xFFFF
                    log("rejected", reason=exc.reason, rejected=robot.core.rejected)
                    continue
                is_command = len(body) > 1 and body[1] == frames.COMMAND
                reply = robot.receive(body)
                if reply is None:
                    continue
                if is_command:
                    counters["commands"] += 1
                encoded = frames.cobs_encode(reply)
                if corrupt and rng.random() < corrupt:
                    encoded = _flip_bit(encoded, rng)
                    counters["corrupted_out"] += 1
                    log("corrupted", direction="out")
                os.write(master, encoded + bytes([frames.DELIMITER]))
                counters["frames_out"] += 1
                if silent_after is not None and counters["commands"] >= silent_after:
                    silent = True
                    log("silent", after_commands=counters["commands"])
                    break
    except _Stop:
        pass
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        counters.update(rejected=robot.core.rejected, watchdog_stops=robot.core.watchdog_stops,
                        executed=robot.executed, reached_target=robot.reached_target)
        log("exit", pose=robot.pose(), **counters)
        os.close(master)
        os.close(slave)
    return counters
