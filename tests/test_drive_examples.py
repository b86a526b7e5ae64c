"""The thesis hardware end to end: the robot-thesis-hardware preset's policy driven with the shipped
configurations (examples/robot/) and the defaults, over a stand-in I²C bus with gpiozero's mock pins and over
a pty to the emulated robot, and the Pi copy (runtime.py + device/ alone) under every Python it claims."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

import tdlab
from tdlab import runtime
from tdlab.agent import load_agent
from tdlab.device import drive as device_drive
from tdlab.emulator import drive as emulated_drive
from tdlab.device.config import THESIS_HARDWARE_RAYS, load_config
from tdlab.experiment.study import read_study
from tdlab.export import export_policy
from test_emulator_serial import Emulator, greedy_episode, read_log
from test_export_runtime import INTERPRETERS, interpreter
from exact_echo_pins import exact_echo_pins

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples" / "robot"
DEVICE = Path(device_drive.__file__).parent
RAYS_OPTION = ",".join("{:g}".format(a) for a in THESIS_HARDWARE_RAYS)
#: Distances (m) the mock HC-SR04s echo, one per ray, all different so that a swapped pin shows.
DISTANCES_M = [0.5, 1.0, 1.5, 2.0, 2.5]
SPEED_OF_SOUND = 343.26  # m/s, gpiozero's DistanceSensor


@pytest.fixture(scope="module")
def hardware(tmp_path_factory):
    """The robot-thesis-hardware preset at 1 seed: its agent's greedy episode reaches the target."""
    directory = tmp_path_factory.mktemp("hardware") / "run"
    tdlab.run("robot-thesis-hardware", seeds=1).save(directory, plots=False)
    agent = load_agent(directory, 0)
    actions, success = greedy_episode(agent)
    assert success, "the preset's seed-0 agent no longer reaches the target in its greedy test"
    policy = directory.parent / "policy.json"
    export_policy(directory, 0, policy)
    return {"policy": policy, "actions": actions}


def test_the_preset_trains_the_hardware_sensors_and_the_defaults_and_examples_match_it(hardware):
    policy = runtime.Policy.load(hardware["policy"])
    assert policy.obs_dim == 7 and policy.bins == [3] * 5 + [5, 2]  # the thesis state for five rays
    study = read_study("robot-thesis-hardware")
    assert study["env"]["rays"] == THESIS_HARDWARE_RAYS == [-90, -45, 0, 45, 90]
    reference = read_study("robot-collision-avoidance")
    for key in ("episodes", "seeds", "seed", "test_episodes", "learner", "exploration", "features"):
        assert study[key] == reference[key], key
    assert {k: v for k, v in study["env"].items() if k != "rays"} == {
        k: v for k, v in reference["env"].items() if k != "rays"}
    for config in (load_config(None), load_config(EXAMPLES / "thesis-i2c.json"), load_config(EXAMPLES / "serial.json")):
        config.check_policy(policy)  # refuses a configuration that does not fit the policy
        assert config.rays == THESIS_HARDWARE_RAYS
    defaults, thesis = load_config(None), load_config(EXAMPLES / "thesis-i2c.json")
    assert defaults.resolve_sensors("i2c") == thesis.resolve_sensors("i2c") == "gpio"
    assert (defaults.ultrasonic, defaults.whisker_pins) == (thesis.ultrasonic, thesis.whisker_pins)
    assert load_config(EXAMPLES / "serial.json").resolve_sensors("serial") == "link"


# ----------------------------------------------------------------------------- I²C + the Pi's GPIO (stand-ins)


class StandInBus:
    """An ``smbus2.SMBus(1)`` stand-in: records every one-byte write to its address."""

    opened = []

    def __init__(self, bus):
        self.bus, self.written, self.closed = bus, [], False
        StandInBus.opened.append(self)

    def write_byte(self, address, value):
        if address != 0x04:
            raise OSError(121, "Remote I/O error")
        self.written.append(value)

    def close(self):
        self.closed = True


@pytest.fixture
def mock_pins(monkeypatch):
    """gpiozero's mock pin factory as the default, each ray's trigger echoing its own distance exactly."""
    import gpiozero
    from gpiozero.pins.mock import MockFactory

    ExactEchoPin, ExactTriggerPin = exact_echo_pins()

    factory = MockFactory()
    config = load_config(EXAMPLES / "thesis-i2c.json")
    for (trigger, echo), metres in zip(config.ultrasonic, DISTANCES_M):
        factory.pin(trigger, pin_class=ExactTriggerPin, echo_pin=factory.pin(echo, pin_class=ExactEchoPin),
                    echo_time=2 * metres / SPEED_OF_SOUND)
    monkeypatch.setattr(gpiozero.Device, "pin_factory", factory)
    yield factory
    factory.reset()


@pytest.mark.filterwarnings("ignore::gpiozero.exc.PWMSoftwareFallback", "ignore::gpiozero.exc.DistanceSensorNoEcho")
@pytest.mark.parametrize("config", ["thesis-i2c.json", None], ids=["example", "defaults"])
def test_the_thesis_wiring_drives_over_i2c_with_the_sensors_on_the_pis_gpio(hardware, mock_pins, monkeypatch,
                                                                            tmp_path, config):
    """The README's Pi command (``--robot i2c:1:0x04``), with the example configuration or none at all."""
    import smbus2

    StandInBus.opened = []
    monkeypatch.setattr(smbus2, "SMBus", StandInBus)
    log = tmp_path / "steps.jsonl"
    args = [str(hardware["policy"]), "--robot", "i2c:1:0x04", "--steps", "6", "--rate", "4", "--log", str(log)]
    status = emulated_drive.main(args + (["--config", str(EXAMPLES / config)] if config else []))
    steps, summary = read_log(log)
    assert status == device_drive.STEPS == 4, summary
    (bus,) = StandInBus.opened
    assert bus.bus == 1 and bus.closed
    # Every step's command byte went to 0x04 as one byte, then the stop.
    assert bus.written == [s["code"] for s in steps] + [0] and summary["link"]["kind"] == "i2c"
    measured = [s for s in steps if s["action"] is not None]
    # The first steps may come before gpiozero's first echo (a fault, held still); then each ray reads its sensor.
    assert len(measured) >= 3 and all(s["action"] is None for s in steps[:len(steps) - len(measured)])
    for step in measured:
        assert step["observation"][:5] == pytest.approx([100 * m for m in DISTANCES_M], abs=1e-3)
        assert step["raw"]["whiskers"] == [False, False]
        assert step["action_name"] == runtime.Policy.load(hardware["policy"]).action_names[step["action"]]


def test_the_thesis_wiring_refuses_what_it_cannot_do(hardware, tmp_path, capsys):
    framed = tmp_path / "framed.json"
    framed.write_text(json.dumps({"link": {"i2c_mode": "framed"}}))  # 5 rays do not fit in a 32-byte I²C reply
    assert emulated_drive.main([str(hardware["policy"]), "--robot", "i2c:1", "--config", str(framed)]) == 2
    assert "at most 4 rays" in capsys.readouterr().err
    linked = tmp_path / "link.json"
    linked.write_text(json.dumps({"sensors": {"source": "link"}}))
    assert emulated_drive.main([str(hardware["policy"]), "--robot", "i2c:1", "--config", str(linked)]) == 2
    assert "one-byte" in capsys.readouterr().err


# ----------------------------------------------------------------------------- serial, against the emulator


def test_the_serial_example_drives_the_emulated_robot_to_the_target_unconfirmed(hardware, tmp_path):
    emulator = Emulator(tmp_path, "--rays", RAYS_OPTION)
    try:
        log = tmp_path / "steps.jsonl"
        status = emulated_drive.main([str(hardware["policy"]), "--robot", "serial:{}".format(emulator.device),
                                    "--config", str(EXAMPLES / "serial.json"), "--rate", "100", "--log", str(log)])
    finally:
        events = emulator.stop()
    steps, summary = read_log(log)
    # Dead reckoning is all the drive knows: it says so, with its own exit status ...
    assert status == device_drive.EXIT_STATUS["target-dead-reckoning"] == 9, summary
    assert summary["outcome"] == "target-dead-reckoning" and "unconfirmed" in summary["detail"]
    # ... although here the emulated car did arrive, on tdlab's greedy path, with five rays over the link.
    assert [s["action"] for s in steps] == hardware["actions"] and summary["faults"] == 0
    assert any(e["event"] == "target" for e in events)
    assert all(len(s["raw"]["distance_mm"]) == 5 for s in steps)


# ----------------------------------------------------------------------------- the Pi copy, every claimed Python


def test_every_claim_of_the_device_sides_python_is_the_oldest_one_tested():
    """"Python 3.8+" wherever the device side says it, and CPython 3.8 is what the copy below runs under."""
    claims = {
        DEVICE / "__init__.py": r"Python (\d\.\d+)\+", DEVICE / "drive.py": r"Python (\d\.\d+)\+",
        Path(runtime.__file__): r"works on Python (\d\.\d+) or newer",
        ROOT / "docs" / "robot-hardware.md": r"Python ≥ (\d\.\d+)",
    }
    for path, pattern in claims.items():
        assert set(re.findall(pattern, path.read_text(encoding="utf-8"))) == {"3.8"}, path
    assert INTERPRETERS == ["this-python", "python3.8"]


@pytest.mark.parametrize("which", INTERPRETERS)
def test_the_pi_copy_drives_over_serial_under_every_claimed_python(which, hardware, tmp_path):
    import serial  # pyserial: pure Python, copied beside runtime.py as a Pi's pip install would provide it

    python = interpreter(which)
    robot = tmp_path / "robot"
    robot.mkdir()
    shutil.copy(runtime.__file__, robot / "runtime.py")
    shutil.copytree(DEVICE, robot / "device", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(Path(serial.__file__).parent, robot / "serial", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(hardware["policy"], robot / "policy.json")
    shutil.copy(EXAMPLES / "serial.json", robot / "serial.json")

    def run(*args, timeout=120):
        return subprocess.run([python, "-I", "-S", "runtime.py", *args], cwd=robot, capture_output=True, text=True,
                              timeout=timeout)

    usage = run("--help")
    assert usage.returncode == 0 and "runtime.py drive POLICY.json --robot" in usage.stdout
    drive_help = run("drive", "--help")
    words = " ".join(drive_help.stdout.split())
    assert drive_help.returncode == 0 and "needs tdlab" in words and "9 target reached by dead reckoning" in words
    sim = run("drive", "policy.json", "--robot", "sim", "--log", "sim.jsonl")
    assert sim.returncode == 2 and "needs tdlab" in sim.stderr and not (robot / "sim.jsonl").exists()
    emulator = Emulator(tmp_path, "--rays", RAYS_OPTION)
    try:
        result = run("drive", "policy.json", "--robot", "serial:{}".format(emulator.device), "--config", "serial.json",
                     "--rate", "100", "--steps", "5", "--log", "steps.jsonl")
    finally:
        emulator.stop()
    assert result.returncode == device_drive.STEPS, result.stderr
    steps, summary = read_log(robot / "steps.jsonl")
    assert [s["action"] for s in steps] == hardware["actions"][:5] and summary["stop_acknowledged"]


def test_every_exit_status_is_documented_where_the_others_are():
    """docs/robot-hardware.md's table, the drive's --help and its docstring list the same statuses."""
    text = (ROOT / "docs" / "robot-hardware.md").read_text(encoding="utf-8")
    table = text[text.index("| exit status | ending |"):]
    table = table[:table.index("\n\n")]
    documented = set()
    for row in table.splitlines()[2:]:
        documented.update(int(v) for v in row.split("|")[1].split("/"))
    assert documented == set(device_drive.EXIT_STATUS.values())
    assert "| 9 | target reached by dead reckoning (unconfirmed)" in table
    for status in device_drive.EXIT_STATUS.values():
        assert "{} ".format(status) in device_drive.EXIT_STATUS_TEXT
        assert "{} ".format(status) in " ".join(device_drive.__doc__.split())
