"""The drive loop: sense → observation → greedy action → command → log, at a fixed rate, failing safe.

Standard library only (Python 3.8+); run it on the robot's computer with
``python runtime.py drive POLICY.json --robot ROBOT [options]`` or ``tdlab
drive …`` (see :func:`main` for every option).  This package imports nothing
but the standard library: its caller hands it the policy reader (``runtime.py``
and ``tdlab drive`` do), and ``tdlab drive`` also the sim robot and a YAML
reader (:mod:`tdlab.emulator.drive`).

One step, every ``1 / rate`` seconds:

1. the pose (dead reckoning or the external feed); inside the target zone →
   the drive ends: *target reached* when an external pose says so, *target
   reached by dead reckoning (unconfirmed)* when only the integrated commands
   do (nothing the robot senses confirms it, so it has its own exit status);
2. the readings (rays and whiskers); a closed whisker → *collision*;
3. a step with a faulty reading or pose does not act on it: it sends the hold
   code (5, "nothing": the robot stands still and its watchdog stays fed), and
   ``max_faults`` faulty steps in a row end the drive;
4. otherwise ``[rays…, distance, angle]`` → the policy's greedy action
   (argmax, ties to the lowest index) → its command byte, sent with a
   time-to-live; dead reckoning applies the motion once the robot acknowledged.
   A step that overran its period (``1 / rate``) between the readings'
   arrival and its decision (a slow policy) would act on readings that are
   stale by then: it is a fault like a stale reading (the hold code instead of
   the action, ``"overrun_ms"`` in its log line, counted toward
   ``max_faults``; repeated overruns end the drive, *overruns*).  The time the
   readings take to arrive is the readings' own age check;
5. one JSON line in the step log.

Every way out (the target, a collision, ``--steps``, a link failure, repeated
faults, SIGINT/SIGTERM, any exception) sends the stop code before the process
ends; the firmware's watchdog stops the robot if the computer itself dies.

Exit status (:data:`EXIT_STATUS`): 0 target reached (an external pose), 1
internal error, 2 bad input, 3 collision (a whisker closed), 4 ``--steps`` used
up, 5 link failure, 6 repeated sensor faults, 7 pose lost (repeated pose
faults), 8 repeated overruns (steps slower than their period), 9 target reached
by dead reckoning (unconfirmed), 130 SIGINT, 143 SIGTERM.  A start that is
refused (2) or whose link fails before the first step (5) writes no log file.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import time
import traceback

from . import frames
from .config import ConfigError, load_config
from .links import I2CLink, LinkError, MissingPackage, SerialLink, parse_robot
from .pose import DeadReckoning, ExternalPose, PoseError, arrived, observation
from .sensors import GpioSensors, LinkSensors
from .steplog import StepLog, check_new

TARGET, ERROR, BAD_INPUT, COLLISION, STEPS, LINK, SENSORS, POSE, OVERRUNS, DEAD_RECKONED = 0, 1, 2, 3, 4, 5, 6, 7, 8, 9
SIGINT_STATUS, SIGTERM_STATUS = 128 + signal.SIGINT, 128 + signal.SIGTERM
EXIT_STATUS = {"target": TARGET, "error": ERROR, "bad-input": BAD_INPUT, "collision": COLLISION,
               "steps": STEPS, "link-failure": LINK, "sensor-faults": SENSORS, "pose-lost": POSE, "overruns": OVERRUNS,
               "target-dead-reckoning": DEAD_RECKONED, "sigint": SIGINT_STATUS, "sigterm": SIGTERM_STATUS}
#: The exit statuses as ``--help`` and the docs list them.
EXIT_STATUS_TEXT = ("0 target reached (an external pose says so), 1 internal error, 2 bad input (nothing started, no "
                    "file written), 3 collision, 4 --steps used up, 5 link failure, 6 repeated sensor faults, 7 pose "
                    "lost, 8 repeated overruns, 9 target reached by dead reckoning (unconfirmed), 130 SIGINT, "
                    "143 SIGTERM")
DEFAULT_STEPS = 1000


class _Signalled(BaseException):
    """Raised inside the loop by SIGINT/SIGTERM (a BaseException, so that no ``except Exception`` eats it)."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


class Outcome:
    """How a drive ended: ``name`` (a key of :data:`EXIT_STATUS`), ``status``, ``summary``, ``detail``."""

    def __init__(self, name: str, detail: str = ""):
        self.name, self.status, self.detail = name, EXIT_STATUS[name], detail
        self.summary = {}


def _signals_raise():
    """SIGINT and SIGTERM raise :class:`_Signalled` in the loop; returns the previous handlers."""

    def handler(signum, frame):
        # The first signal ends the loop; later ones must not interrupt the stop on the way out.
        for s in (signal.SIGINT, signal.SIGTERM):
            signal.signal(s, signal.SIG_IGN)
        raise _Signalled(signum)

    previous = {}
    for s in (signal.SIGINT, signal.SIGTERM):
        previous[s] = signal.signal(s, handler)
    return previous


def drive(policy, link, sensors, pose, config, steps: int = DEFAULT_STEPS, rate: float = None, log: StepLog = None,
          out=sys.stderr) -> Outcome:
    """Drive ``policy`` until it ends (see the module docstring); always sends the stop code last."""
    rate = rate or 1000.0 / config.motion_ms
    period = 1.0 / rate
    ttl_ms = config.ttl_ms or max(1, min(0xFFFF, int(round(2000.0 * period))))
    log = log or StepLog(None)
    names = policy.action_names
    started, started_at = time.monotonic(), time.time()
    fault_counts, faulty_steps, consecutive = {}, 0, 0
    last_fault_kind = None
    periods, step, last_answer = [], 0, started
    outcome = None
    previous_handlers = {}
    try:  # the handlers are installed inside the try, so that a signal at any moment still leaves through the stop
        if _in_main_thread():
            previous_handlers = _signals_raise()
        next_tick = started
        while outcome is None:
            if step >= steps:
                outcome = Outcome("steps", "{} steps without reaching the target".format(steps))
                break
            now = time.monotonic()
            if now < next_tick:
                time.sleep(next_tick - now)
            tick = time.monotonic()
            if step:
                periods.append(tick - last_tick)
            last_tick = tick
            next_tick = max(next_tick + period, tick)  # late: start the next period now, never burst
            record = {"step": step, "t": round(tick - started, 6)}
            faults = []
            try:
                where = pose.current()
                record["pose"] = [round(v, 6) for v in where]
            except PoseError as exc:
                where = None
                faults.append(("pose", str(exc)))
                record["pose"] = None
            if where is not None and arrived(where, config.car, config.target):
                outcome = _arrival(pose, where)
                log.write(dict(record, event=outcome.name))
                break
            sensed = sensors.read()
            last_answer = read_at = time.monotonic()
            record.update(raw=sensed.raw, faults=sensed.faults, whiskers=sensed.whiskers)
            if sensed.contact:
                outcome = Outcome("collision", "a whisker closed ({})".format(sensed.whiskers))
                log.write(dict(record, event="collision"))
                break
            faults += [("sensor", "ray {}: {}".format(i + 1, f)) for i, f in enumerate(sensed.faults) if f]
            decided = None
            if not faults:
                obs = observation(sensed.rays, where, config.target_point)
                action = policy.act(obs)
                spent = time.monotonic() - read_at
                if spent > period:  # the readings are stale by now: do not act on them
                    record["overrun_ms"] = round(spent * 1000.0, 3)
                    faults.append(("overrun", "deciding took {:.1f} ms, more than the period of {:.1f} ms".format(
                        spent * 1000.0, period * 1000.0)))
                else:
                    decided = obs, action
            if faults:
                faulty_steps += 1
                consecutive += 1
                for kind, text in faults:
                    key = text.split(": ", 1)[-1].split(" (")[0] if kind == "sensor" else kind
                    fault_counts[key] = fault_counts.get(key, 0) + 1
                last_fault_kind = faults[-1][0]
                if consecutive >= config.max_faults:
                    name = {"pose": "pose-lost", "overrun": "overruns"}.get(last_fault_kind, "sensor-faults")
                    outcome = Outcome(name, "{} faulty steps in a row; last: {}".format(
                        consecutive, "; ".join(t for _, t in faults)))
                    log.write(dict(record, event=name))
                    break
                sent = time.monotonic()
                status = link.command(config.hold_code, ttl_ms)
                last_answer = time.monotonic()
                record.update(observation=None, state=None, action=None, action_name=None, code=config.hold_code,
                              status=frames.ACK_STATUS.get(status, status),
                              latency_ms=round((last_answer - sent) * 1000.0, 3))
            else:
                consecutive = 0
                obs, action = decided
                name = names[action]
                code = config.codes[name]
                sent = time.monotonic()
                status = link.command(code, ttl_ms)
                last_answer = time.monotonic()
                if status in (frames.ACCEPTED, frames.DUPLICATE):  # DUPLICATE: it ran once, its ACK was lost
                    pose.commanded(name)
                record.update(observation=obs, state=policy.state_index(obs) if policy.tabular else None,
                              action=action, action_name=name, code=code,
                              status=frames.ACK_STATUS.get(status, status),
                              latency_ms=round((last_answer - sent) * 1000.0, 3))
            log.write(record)
            step += 1
    except LinkError as exc:
        outcome = Outcome("link-failure", str(exc))
    except _Signalled as exc:
        outcome = Outcome("sigint" if exc.signum == signal.SIGINT else "sigterm",
                          "stopped by {}".format(signal.Signals(exc.signum).name))
    except Exception as exc:  # noqa: BLE001 - any failure still stops the robot below
        outcome = Outcome("error", "{}: {}".format(type(exc).__name__, exc))
        traceback.print_exc(file=out)
    finally:
        ended = time.monotonic()
        stop_acknowledged = link.stop()
        for handler in (sensors, pose):
            try:
                handler.close()
            except Exception:  # noqa: BLE001
                pass
        for s, h in previous_handlers.items():
            signal.signal(s, h)
    summary = {
        "steps": step, "outcome": outcome.name, "exit_status": outcome.status, "detail": outcome.detail,
        "faults": faulty_steps, "fault_kinds": fault_counts,
        "mean_period_ms": round(1000.0 * sum(periods) / len(periods), 3) if periods else None,
        "rate_hz": rate, "ttl_ms": ttl_ms, "started_at": round(started_at, 3), "duration_s": round(ended - started, 3),
        "since_last_answer_ms": round((ended - last_answer) * 1000.0, 3),
        "stop_sent": True, "stop_acknowledged": stop_acknowledged,
        "pose_source": pose.source,
        "pose": [round(v, 6) for v in pose.current()] if pose.source == "dead_reckoning" else None,
        "link": dict(link.counters, kind=link.name),
        "robot_rejected": getattr(sensors, "robot_rejected", None),
        "watchdog_reports": getattr(sensors, "watchdog_reports", None),
    }
    outcome.summary = summary
    log.write({"summary": summary})
    return outcome


def _arrival(pose, where) -> Outcome:
    """The outcome of a pose inside the target zone, saying how it is known.

    Only a pose measured from outside (``pose.source: external``) confirms the
    arrival.  A dead-reckoned pose is the sum of the commanded motions: wheel
    slip, a motion the robot cut short, or a command it never ran (a forged or
    replayed frame, a reset) all leave it somewhere else, and no sensor of the
    robot sees the target, so that arrival is reported as unconfirmed, with its
    own exit status.
    """
    if getattr(pose, "source", None) == "external":
        return Outcome("target", "target reached: the external pose ({:.1f}, {:.1f}) is inside the target zone"
                       .format(*where[:2]))
    return Outcome("target-dead-reckoning", "target reached by dead reckoning (unconfirmed): the dead-reckoned pose "
                   "({:.1f}, {:.1f}) is inside the target zone; nothing the robot senses confirms it"
                   .format(*where[:2]))


def _in_main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


# ----------------------------------------------------------------------------- command line


def build_parser(prog: str = "runtime.py drive") -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=prog, description="Drive a robot with an exported tdlab policy (fail-safe; see docs/robot-hardware.md).",
        epilog="exit status: " + EXIT_STATUS_TEXT)
    parser.add_argument("policy", help="a policy file written by `tdlab export`")
    parser.add_argument("--robot", required=True,
                        help="sim (the tdlab arena, in this process: needs tdlab installed, so not on a Pi that has "
                             "only runtime.py and device/), serial:PORT[@BAUD] (default 115200), or "
                             "i2c:BUS[:ADDRESS] (default address 0x04)")
    parser.add_argument("--config", help="the robot's configuration, .json (.yaml too with tdlab drive) "
                                         "(default: the thesis robot: 5 rays at -90, -45, 0, 45, 90 degrees; examples/robot/)")
    parser.add_argument("--steps", type=int, default=DEFAULT_STEPS,
                        help="stop after this many steps (default {})".format(DEFAULT_STEPS))
    parser.add_argument("--rate", type=float, default=None,
                        help="steps per second (default 1000 / motion.motion_ms: one motion per step)")
    parser.add_argument("--log", help="write one JSON line per step, then a summary line, to this new file "
                                      "(created when the drive starts: a refused start writes nothing)")
    parser.add_argument("--map", help="sim only: a tdlab arena map file (default the thesis arena)")
    return parser


class _ArgumentError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise _ArgumentError(message)


def _close_all(sensors, pose, link, log) -> None:
    """Close what was opened before the drive could start; a link gets the stop code first."""
    for part in (sensors, pose, link, log):
        if part is not None:
            if part is link:
                part.stop()
            part.close()


def main(argv=None, prog: str = "runtime.py drive", *, load_policy, links=None, read_yaml=None) -> int:
    """The ``drive`` command; returns the exit status (bad input: one line on stderr, status 2).

    The caller hands over what this package does not import (it has the
    standard library only, and sits below ``runtime.py``):

    * ``load_policy(path)``: the policy (``runtime.Policy.load``; a bad file
      raises a ValueError);
    * ``links``: openers of further ``--robot`` kinds, ``kind → opener(config,
      where, map_file) -> link``: ``tdlab drive`` gives ``sim``
      (:mod:`tdlab.emulator.drive`); serial and I²C are this package's own;
    * ``read_yaml(text, source) -> data``: reads a ``.yaml`` configuration
      (without it the configuration is JSON).
    """
    links = dict(links or {})
    parser = build_parser(prog)
    parser.__class__ = _Parser
    try:
        args = parser.parse_args(argv)
    except _ArgumentError as exc:
        print("error: {}".format(exc), file=sys.stderr)
        return BAD_INPUT

    link = sensors = pose = log = None
    try:
        if args.steps < 1:
            raise ConfigError("--steps: needs at least 1 (got {})".format(args.steps))
        if args.rate is not None and not 0 < args.rate <= 1000:
            raise ConfigError("--rate: needs 0 < HZ ≤ 1000 (got {:g})".format(args.rate))
        kind, where = parse_robot(args.robot)
        if kind == "sim" and "sim" not in links:
            raise MissingPackage("--robot sim needs tdlab (the sim is its emulated robot): run tdlab drive --robot sim "
                                 "where tdlab is installed (pip install tdlab); a robot drives over serial: or i2c:")
        policy = load_policy(args.policy)
        if "CollisionAvoidance" not in policy.env_id:
            raise ConfigError("{}: a policy for {} cannot drive a robot (it needs tdlab/CollisionAvoidance-v0)"
                              .format(args.policy, policy.env_id))
        config = load_config(args.config, read_yaml)
        config.check_policy(policy)
        rate = args.rate or 1000.0 / config.motion_ms
        period_ms = 1000.0 / rate
        if args.map is not None and kind != "sim":
            raise ConfigError("--map: only the sim robot has a map (got --robot {})".format(args.robot))
        if args.map is not None and not os.path.isfile(args.map):
            raise ConfigError("--map {}: no map file there".format(args.map))
        config.resolve_sensors(kind)
        if kind == "i2c" and config.i2c_mode == "byte" and config.sensor_source == "link":
            raise ConfigError("config.sensors.source: link needs readings from the robot, which the one-byte I2C "
                              "mode cannot send; use sensors.source: gpio (or auto) or link.i2c_mode: framed")
        if kind == "i2c" and config.sensor_source == "link" and len(config.rays) > frames.MAX_I2C_RAYS:
            raise ConfigError("config.sensors.rays: an I2C reply holds at most {} rays (got {}); put the sensors "
                              "on the Pi (sensors.source: gpio) or use the serial link".format(
                                  frames.MAX_I2C_RAYS, len(config.rays)))
        if kind == "sim" and config.sensor_source != "link":
            raise ConfigError("config.sensors.source: the sim robot reports its rays over the link (got gpio)")
        check_new(args.log)  # refused now; the file itself is created when the drive starts
        if kind in links:
            link = links[kind](config, where, map_file=args.map)
        elif kind == "serial":
            link = SerialLink(where["port"], where["baud"], config.ack_timeout_ms, config.retries, config.stop_code)
        else:
            link = I2CLink(where["bus"], where["address"], config.i2c_mode, config.ack_timeout_ms, config.retries,
                           config.stop_code)
        sensor_age = config.sensor_max_age_ms or period_ms
        if config.sensor_source == "link":
            sensors = LinkSensors(link, len(config.rays), config.units_per_metre, config.ray_range, sensor_age)
        else:
            sensors = GpioSensors(config.ultrasonic, config.whisker_pins, config.max_distance_m,
                                  config.units_per_metre, config.ray_range, sensor_age)
        if config.pose_source == "external":
            pose = ExternalPose(config.pose_path, config.pose_max_age_ms or period_ms)
        else:
            pose = DeadReckoning(config.start, config.moves)
        if kind != "i2c" or config.i2c_mode == "framed":  # one-byte I²C has no answers to wait for
            # The robot's WELCOME names its sensors: a configuration that reads them at other angles is refused.
            link.wait_ready(config.startup_ms, rays=config.rays if config.sensor_source == "link" else None)
    except (ConfigError, MissingPackage, ValueError, PoseError) as exc:  # a bad policy file: a ValueError
        _close_all(sensors, pose, link, log)
        print("error: {}".format(exc), file=sys.stderr)
        return BAD_INPUT
    except LinkError as exc:
        _close_all(sensors, pose, link, log)
        print("error: {} (nothing was driven{})".format(exc, "; no log written" if args.log else ""), file=sys.stderr)
        return LINK
    try:
        log = StepLog(args.log)
    except ValueError as exc:  # created since it was checked
        _close_all(sensors, pose, link, log)
        print("error: {}".format(exc), file=sys.stderr)
        return BAD_INPUT
    try:
        outcome = drive(policy, link, sensors, pose, config, steps=args.steps, rate=rate, log=log)
    finally:
        link.close()
        log.close()
    s = outcome.summary
    print("{}: {} (exit {}); {} steps, {} faulty; mean period {} ms; stop {}".format(
        outcome.name, outcome.detail, outcome.status, s["steps"], s["faults"], s["mean_period_ms"],
        "acknowledged" if s["stop_acknowledged"] else "sent, not acknowledged"), file=sys.stderr)
    return outcome.status
