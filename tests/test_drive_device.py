"""The drive loop on the device: standard library only, bad input refused, every way out stops the robot,
I²C through a stand-in SMBus, gpiozero's mock pins for the sensors, dead reckoning and an external pose."""

from __future__ import annotations

import ast
import json
import os
import shutil
import signal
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
from tdlab.device import frames
from tdlab.device.config import ConfigError, RobotConfig, load_config
from tdlab.device.drive import drive
from tdlab.device.links import I2CLink, LinkError
from tdlab.device.pose import DeadReckoning, ExternalPose, PoseError, observation
from tdlab.device.sensors import GpioSensors, LinkSensors
from tdlab.device.steplog import StepLog
from tdlab.emulator.sim_link import SimLink
from tdlab.emulator.robot import EmulatedRobot
from tdlab.export import export_policy
from exact_echo_pins import exact_echo_pins

DEVICE = Path(device_drive.__file__).parent
RUNTIME = Path(runtime.__file__)
#: The preset's rays (the default configuration is the thesis robot's five sensors).
THREE_RAYS = {"sensors": {"rays": [-60, 0, 60]}}


def three_rays(folder: Path, **sections) -> str:
    """A configuration file for the 3-ray policy of these tests, with ``sections`` merged in."""
    data = {key: dict(value) for key, value in THREE_RAYS.items()}
    for key, value in sections.items():
        data.setdefault(key, {}).update(value)
    path = folder / "three-rays-{}.json".format(len(list(folder.glob("three-rays-*.json"))))
    path.write_text(json.dumps(data))
    return str(path)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A policy of the robot-collision-avoidance preset (2 seeds) whose greedy episode reaches the target."""
    directory = tmp_path_factory.mktemp("drive") / "run"
    tdlab.run("robot-collision-avoidance", seeds=2).save(directory, plots=False)
    for k in range(2):
        agent = load_agent(directory, k)
        env = agent.make_env()
        obs, _ = env.reset(seed=0)
        actions = []
        while True:
            actions.append(agent.act(obs))
            obs, _, terminated, truncated, info = env.step(actions[-1])
            if terminated or truncated:
                break
        if info["success"]:
            policy_file = directory.parent / "policy.json"
            export_policy(directory, k, policy_file)
            return {"file": policy_file, "policy": runtime.Policy.load(policy_file), "actions": actions}
    pytest.fail("no agent reached the target")


def summary_of(path: Path) -> dict:
    return json.loads(path.read_text().splitlines()[-1])["summary"]


def steps_of(path: Path) -> list:
    lines = [json.loads(line) for line in path.read_text().splitlines()[:-1]]
    return [line for line in lines if "event" not in line]


# ----------------------------------------------------------------------------- standard library only


def test_the_device_package_imports_only_the_standard_library_anywhere():
    """Lazy imports included: no PyYAML, nothing of tdlab (not even runtime.py, which imports the drive loop)."""
    for path in sorted(DEVICE.glob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"), feature_version=(3, 8))  # Python 3.8's grammar
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:  # within the package
                    continue
                names = [node.module]
            else:
                if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
                    assert node.func.id not in ("__import__", "exec", "eval"), path
                continue
            for name in names:
                assert name.split(".")[0] in sys.stdlib_module_names, (path.name, name)
    text = (DEVICE / "links.py").read_text() + (DEVICE / "sensors.py").read_text()
    for package in ("pyserial", "smbus2", "gpiozero"):
        assert f'"{package}"' in text  # imported by name through links.require, with the package named


@pytest.fixture
def copied(tmp_path, trained):
    """runtime.py and device/ alone in a folder, as documented for the Raspberry Pi."""
    shutil.copy(RUNTIME, tmp_path / "runtime.py")
    shutil.copytree(DEVICE, tmp_path / "device", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(trained["file"], tmp_path / "policy.json")
    return tmp_path


def test_the_copied_drive_runs_without_site_packages_and_names_missing_packages(copied):
    def run(*args):
        return subprocess.run([sys.executable, "-I", "-S", "runtime.py", "drive", "policy.json", *args], cwd=copied,
                              capture_output=True, text=True, timeout=120)

    (copied / "framed.json").write_text('{"link": {"i2c_mode": "framed"}, "sensors": {"rays": [-60, 0, 60]}}')
    for robot, package in (("serial:/dev/ttyACM0", "pyserial"), ("i2c:1:0x04", "smbus2"), ("sim", "tdlab")):
        for attempt in range(2):  # a refused start leaves no log behind, so the same command is refused alike
            result = run("--robot", robot, "--config", "framed.json", "--log", "steps.jsonl")
            assert result.returncode == 2, result.stderr
            assert result.stderr.count("\n") == 1 and f"pip install {package}" in result.stderr, result.stderr
            assert not (copied / "steps.jsonl").exists()
    (copied / "robot.yaml").write_text("link: {retries: 2}\nsensors: {rays: [-60, 0, 60]}\n")
    result = run("--robot", "serial:/dev/ttyACM0", "--config", "robot.yaml")  # the robot reads JSON
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert "write the same keys as JSON" in result.stderr and "tdlab drive" in result.stderr, result.stderr
    help_text = run("--help")
    assert help_text.returncode == 0 and "exit status" in help_text.stdout


# ----------------------------------------------------------------------------- the sim robot, bad input


def test_sim_drive_reaches_the_target_like_the_greedy_test(trained, tmp_path):
    log = tmp_path / "steps.jsonl"
    status = emulated_drive.main([str(trained["file"]), "--robot", "sim", "--rate", "250", "--log", str(log),
                                "--config", three_rays(tmp_path)])
    assert status == device_drive.EXIT_STATUS["target-dead-reckoning"] == 9  # only dead reckoning says so
    steps = steps_of(log)
    assert [s["action"] for s in steps] == trained["actions"]
    summary = summary_of(log)
    assert summary["outcome"] == "target-dead-reckoning" and summary["pose_source"] == "dead_reckoning"
    assert "unconfirmed" in summary["detail"]
    assert summary["stop_acknowledged"] and summary["mean_period_ms"] > 0
    # --steps: ends (status 4) before the target, with a stop.
    log2 = tmp_path / "short.jsonl"
    assert emulated_drive.main([str(trained["file"]), "--robot", "sim", "--rate", "250", "--steps", "10",
                              "--log", str(log2), "--config", three_rays(tmp_path)]) == device_drive.STEPS == 4
    assert summary_of(log2)["steps"] == 10 and summary_of(log2)["stop_acknowledged"]


def test_bad_input_is_refused_with_status_2_naming_it(trained, tmp_path, capsys):
    policy = str(trained["file"])
    existing = tmp_path / "mine.jsonl"
    existing.write_text("keep me\n")
    cases = [
        (["--robot", "usb"], "--robot usb"),
        (["--robot", "i2c:1:0x99"], "0x99"),
        (["--robot", "serial:/dev/x@fast"], "baud"),
        (["--robot", "sim", "--steps", "0"], "--steps"),
        (["--robot", "sim", "--rate", "-1"], "--rate"),
        (["--robot", "sim", "--log", str(existing)], "exists"),
        (["--robot", "i2c:1", "--config", three_rays(tmp_path, sensors={"source": "link"})], "one-byte"),
        (["--robot", "sim"], "the default is the thesis robot's five sensors"),  # a 3-ray policy, 5 default rays
    ]
    configs = {
        "unknown.json": ({"link": {"retry": 3}}, "config.link.retry"),
        "budget.json": ({"link": {"ack_timeout_ms": 200, "retries": 3}}, "config.link.ack_timeout_ms"),
        "rays.json": ({"sensors": {"rays": [0, 45]}}, "config.sensors.rays"),
        "stop.json": ({"motion": {"stop_code": 3}}, "config.motion.stop_code"),
        "codes.json": ({"motion": {"codes": {"forward": 1, "left": 2, "right": 300}}}, "config.motion.codes.right"),
        "pins.json": ({"sensors": {"source": "gpio", "gpio": {"whiskers": [23, 26]}}}, "pin 23"),
        "pose.json": ({"pose": {"source": "external"}}, "config.pose.external"),
    }
    for name, (data, message) in configs.items():
        (tmp_path / name).write_text(json.dumps(data))
        cases.append((["--robot", "sim", "--config", str(tmp_path / name)], message))
    (tmp_path / "broken.json").write_text("{")
    cases.append((["--robot", "sim", "--config", str(tmp_path / "broken.json")], "not valid JSON"))
    cases.append((["--robot", "sim", "--config", str(tmp_path / "robot.toml")], "robot.toml"))
    default_config = three_rays(tmp_path)
    for args, message in cases:
        if "--config" not in args and args != ["--robot", "sim"]:
            args = args + ["--config", default_config]
        assert emulated_drive.main([policy, *args, "--log", str(tmp_path / "never.jsonl")] if "--log" not in args
                                 else [policy, *args]) == 2, args
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err, (args, err)
        assert not (tmp_path / "never.jsonl").exists()
    assert existing.read_text() == "keep me\n"
    assert emulated_drive.main([str(tmp_path / "missing.json"), "--robot", "sim"]) == 2
    assert "missing.json" in capsys.readouterr().err
    car = dict(json.loads(trained["file"].read_text()), env_id="MountainCar-v0")
    (tmp_path / "car.json").write_text(json.dumps(car))
    assert emulated_drive.main([str(tmp_path / "car.json"), "--robot", "sim"]) == 2
    assert "MountainCar-v0 cannot drive a robot" in capsys.readouterr().err
    # The sim's map and the configuration must describe the same arena.
    open_map = {"arena": {"width": 1000, "height": 1000}, "walls": [], "target": [900, 900, 50, 50],
                "start": {"x": 500, "y": 500, "heading": 0}}
    (tmp_path / "open.json").write_text(json.dumps(open_map))
    assert emulated_drive.main([policy, "--robot", "sim", "--map", str(tmp_path / "open.json"), "--config",
                              default_config]) == 2
    assert "config.arena.target" in capsys.readouterr().err
    (tmp_path / "same.json").write_text(json.dumps({"arena": {"target": [900, 900, 50, 50], "target_point": [925, 925],
                                                              "start": [500, 500, 0]}, **THREE_RAYS}))
    assert emulated_drive.main([policy, "--robot", "sim", "--map", str(tmp_path / "open.json"), "--config",
                              str(tmp_path / "same.json"), "--steps", "3", "--rate", "250"]) == 4
    assert emulated_drive.main([policy, "--robot", "serial:/dev/null", "--map", str(tmp_path / "open.json"),
                              "--config", default_config]) == 2
    assert "--map" in capsys.readouterr().err


def test_config_defaults_are_the_thesis_robot_and_yaml_reads_like_json(tmp_path):
    config = load_config(None)
    assert config.start == [700, 500, 0] and config.target == [10, 10, 190, 190] and config.target_point == [60, 60]
    assert config.codes == {"forward": 1, "left": 2, "right": 3} and config.rays == [-90, -45, 0, 45, 90]
    assert config.sensor_source == "auto" and config.i2c_mode == "byte" and len(config.ultrasonic) == 5
    # auto: the one-byte I²C link has no replies, so the sensors are the Pi's; every other link sends them.
    assert [load_config(None).resolve_sensors(kind) for kind in ("i2c", "serial", "sim")] == ["gpio", "link", "link"]
    assert RobotConfig({"link": {"i2c_mode": "framed"}}).resolve_sensors("i2c") == "link"
    assert RobotConfig({"sensors": {"source": "link"}}).resolve_sensors("i2c") == "link"  # as given: refused later
    with pytest.raises(ConfigError, match="3 rays"):  # auto → gpio checks the pins against the rays
        RobotConfig({"sensors": {"rays": [-60, 0, 60]}}).resolve_sensors("i2c")
    assert config.moves == {"forward": (5, 0), "left": (5, 10), "right": (5, -10)}
    assert config.watchdog_ms == 500 and config.motion_ms == 200
    (tmp_path / "r.yaml").write_text("dead_reckoning:\n  forward: {advance: 4.5}\n  backward: {advance: -15}\n")
    with pytest.raises(ConfigError, match="the robot reads JSON"):  # the device alone: standard library only
        load_config(tmp_path / "r.yaml")
    config = load_config(tmp_path / "r.yaml", emulated_drive.read_yaml_config)  # tdlab drive's reader
    assert config.moves["forward"] == (4.5, 0) and config.moves["backward"] == (-15, 0)
    assert config.moves["left"] == (5, 10)
    with pytest.raises(ConfigError, match="config.dead_reckoning.left.speed"):
        RobotConfig({"dead_reckoning": {"left": {"speed": 3}}})
    (tmp_path / "bad.yaml").write_text("link: {retries: [\n")
    with pytest.raises(ConfigError, match="--config .*bad.yaml: not valid YAML"):
        load_config(tmp_path / "bad.yaml", emulated_drive.read_yaml_config)


# ----------------------------------------------------------------------------- fail-safe ways out


@pytest.mark.parametrize("signum, status", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_stops_the_robot_before_the_process_ends(trained, tmp_path, signum, status):
    log = tmp_path / "steps.jsonl"
    process = subprocess.Popen([sys.executable, "-m", "tdlab.cli", "drive", str(trained["file"]), "--robot", "sim",
                                "--rate", "20", "--log", str(log), "--config", three_rays(tmp_path)],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True)
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline and (not log.exists() or len(log.read_text().splitlines()) < 3):
        time.sleep(0.05)
    process.send_signal(signum)
    _, err = process.communicate(timeout=60)
    assert process.returncode == status, err
    summary = summary_of(log)
    assert summary["outcome"] == ("sigterm" if signum == signal.SIGTERM else "sigint")
    assert summary["stop_sent"] and summary["stop_acknowledged"] and 3 <= summary["steps"] < 100


class RecordingSim(SimLink):
    """The sim robot, recording every code sent; raises ``fail`` at command number ``fail_at``."""

    def __init__(self, config, fail_at=None, fail=RuntimeError("a bug in the loop")):
        super().__init__(config)
        self.codes, self.fail_at, self.fail = [], fail_at, fail

    def command(self, code, ttl_ms):
        self.codes.append(code)
        if self.fail_at is not None and len(self.codes) == self.fail_at:
            raise self.fail
        return super().command(code, ttl_ms)


def parts(config, link):
    sensors = LinkSensors(link, len(config.rays), config.units_per_metre, config.ray_range, 1e9)
    return sensors, DeadReckoning(config.start, config.moves)


@pytest.mark.parametrize("failure, outcome, status", [
    (RuntimeError("a bug"), "error", 1), (LinkError("port gone"), "link-failure", 5),
    (KeyboardInterrupt(), None, None)])
def test_every_way_out_sends_the_stop_code_last(trained, tmp_path, failure, outcome, status):
    config = RobotConfig(THREE_RAYS)
    link = RecordingSim(config, fail_at=7, fail=failure)
    sensors, pose = parts(config, link)
    log = StepLog(str(tmp_path / "steps.jsonl"))
    if outcome is None:  # a BaseException that is not a signal still leaves through the stop
        with pytest.raises(KeyboardInterrupt):
            drive(trained["policy"], link, sensors, pose, config, rate=250, log=log)
    else:
        result = drive(trained["policy"], link, sensors, pose, config, rate=250, log=log, out=open(os.devnull, "w"))
        assert (result.name, result.status) == (outcome, status)
        assert summary_of(tmp_path / "steps.jsonl")["outcome"] == outcome
    assert link.codes[-1] == config.stop_code and len(link.codes) == 8
    assert link.robot.core.code == 0  # servos detached


def test_a_whisker_contact_ends_the_drive_as_a_collision(trained, tmp_path):
    config = RobotConfig({"arena": {"start": [700, 500, 90]}, **THREE_RAYS})  # facing left, below the central block
    link = RecordingSim(config)
    link.robot.state[:] = [700, 500, 90]
    sensors, pose = parts(config, link)
    always_forward = runtime.Policy.from_dict(dict(json.loads(trained["file"].read_text()),
                                                   q_table=[[1.0, 0.0, 0.0]] * trained["policy"].n_states))
    result = drive(always_forward, link, sensors, pose, config, rate=250)
    assert result.name == "collision" and result.status == 3
    assert link.robot.contact and link.codes[-1] == 0
    # 5 px a step from x = 700: the car's left edge (x − 17.5) enters the west wall (x < 5) at step 136.
    assert result.summary["steps"] == 136


# ----------------------------------------------------------------------------- I²C through a stand-in SMBus


class StandInBus:
    """An ``smbus2.SMBus`` stand-in with the emulated robot at one address; ``nack`` calls fail with EREMOTEIO."""

    def __init__(self, robot, address=0x04, nack=(), late_reads=0):
        self.robot, self.address, self.nack = robot, address, set(nack)
        self.calls, self.reply, self.closed = [], b"", False
        self.late_reads = late_reads  # reads that still see the previous reply (the Arduino's loop() is busy)
        self.visible, self._pending_reads = b"", 0

    def _call(self, what, address):
        self.calls.append(what)
        if len(self.calls) in self.nack or address != self.address:
            raise OSError(121, "Remote I/O error")

    def write_byte(self, address, value):
        self._call("write_byte", address)
        self.robot.receive_code(value)

    def write_i2c_block_data(self, address, register, data):
        self._call("write_block", address)
        self.reply = self.robot.receive(bytes([register] + list(data))) or b""
        self._pending_reads = self.late_reads

    def i2c_rdwr(self, *messages):
        import ctypes

        for message in messages:
            self._call("read", message.addr)
            if self._pending_reads:
                self._pending_reads -= 1
            else:
                self.visible = self.reply
            data = self.visible.ljust(message.len, b"\x00")[:message.len]
            ctypes.memmove(message.buf, data, message.len)

    def close(self):
        self.closed = True


def test_framed_i2c_drives_to_the_target_through_bus_errors(trained, tmp_path):
    import smbus2

    # Generous timeouts: the bus errors are the faults under test, not a loaded machine's pauses.
    config = RobotConfig({"link": {"i2c_mode": "framed", "ack_timeout_ms": 400, "watchdog_ms": 5000}, **THREE_RAYS})
    robot = EmulatedRobot(watchdog_ms=5000)
    bus = StandInBus(robot, nack={3, 50, 51, 200}, late_reads=2)
    link = I2CLink(bus, 0x04, "framed", config.ack_timeout_ms, config.retries, config.stop_code, smbus=smbus2)
    sensors, pose = parts(config, link)
    log = tmp_path / "steps.jsonl"
    result = drive(trained["policy"], link, sensors, pose, config, rate=250, log=StepLog(str(log)))
    assert result.name == "target-dead-reckoning" and result.summary["steps"] == len(trained["actions"])
    assert link.counters["bus_errors"] == 4 and robot.reached_target and robot.core.code == 0
    # Replies that were not ready yet were read again, not answered by sending the request again.
    # (the previous reply, read again, is the robot's older seq: refused as stale_seq)
    assert link.counters["stale_answers"] + link.counters["stale_seq"] + link.counters["rejected"] > 2 * len(
        trained["actions"])
    assert link.counters["unanswered"] == 0 and all(s["status"] == "accepted" for s in steps_of(log))


def test_one_byte_i2c_retries_a_bounded_number_of_times_then_stops(trained):
    import smbus2

    config = RobotConfig({"sensors": {"source": "gpio", "rays": [-60, 0, 60], "gpio": {"ultrasonic": [
        {"trigger": 23, "echo": 24}, {"trigger": 27, "echo": 22}, {"trigger": 5, "echo": 6}]}}})
    robot = EmulatedRobot()
    bus = StandInBus(robot, nack=set(range(12, 10 ** 6)))  # the bus dies at the 12th transfer
    link = I2CLink(bus, 0x04, "byte", config.ack_timeout_ms, config.retries, config.stop_code, smbus=smbus2)

    class ArenaRays:  # the emulated robot's rays, as the Pi's ultrasonic sensors would read them
        def read(self):
            readings = robot.sensors(robot.clock())
            rays = [d * config.units_per_metre / 1000 for d in readings.distance_mm]
            from tdlab.device.sensors import Sensed

            return Sensed(rays, [None] * 3, [False, False], {})

        def close(self):
            pass

    result = drive(trained["policy"], link, ArenaRays(), DeadReckoning(config.start, config.moves), config,
                   rate=250)
    assert result.name == "link-failure" and result.status == 5
    # 11 commands went through; the 12th failed 1 + retries times, then the stop was tried 1 + retries times.
    assert bus.calls.count("write_byte") == 11 + 2 * (config.retries + 1)
    assert [e for e in bus.calls if e != "write_byte"] == []
    assert robot.executed == 11 and robot.core.code != 0  # the last motion runs on: the watchdog stops it
    robot.clock = lambda: 10 ** 6
    robot.tick()
    assert robot.core.code == 0 and robot.core.watchdog_stops == 1


# ----------------------------------------------------------------------------- gpiozero's mock pins


@pytest.fixture
def mock_factory():
    import gpiozero  # in the test extra
    from gpiozero.pins.mock import MockFactory

    factory = MockFactory()
    yield factory, gpiozero
    factory.reset()


@pytest.mark.filterwarnings("ignore::gpiozero.exc.PWMSoftwareFallback", "ignore::gpiozero.exc.DistanceSensorNoEcho")
def test_ultrasonic_sensors_and_whiskers_on_mock_pins(mock_factory):
    ExactEchoPin, ExactTriggerPin = exact_echo_pins()

    factory, gpiozero = mock_factory
    # Sensor 1 echoes for 10 ms (1.7163 m at 343.26 m/s), sensor 2 never echoes (its trigger drives nothing).
    echo = factory.pin(24, pin_class=ExactEchoPin)
    factory.pin(23, pin_class=ExactTriggerPin, echo_pin=echo, echo_time=0.010)
    sensors = GpioSensors([(23, 24), (27, 22)], [17, 26], max_distance_m=4.0, units_per_metre=100, ray_range=300,
                          max_age_ms=1000, pin_factory=factory, gpiozero=gpiozero)
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            sensed = sensors.read()
            if sensed.rays[0] is not None and sensed.faults[1] == "no echo":
                break
            time.sleep(0.05)
        assert sensed.rays[0] == pytest.approx(0.010 * 343.26 / 2 * 100, abs=1e-6)  # metres × 100 units/m
        assert sensed.rays[1] is None and sensed.faults[1] == "no echo"
        assert sensed.whiskers == [False, False] and not sensed.contact
        factory.pin(26).drive_low()  # the right whisker closes to ground
        assert sensors.read().whiskers == [False, True]
        sensors.max_age_ms = 0.0  # every reading is now older than allowed: a fault, not a number
        assert sensors.read().faults[0].startswith("stale")
    finally:
        sensors.close()
    # gpiozero's close() drops the trigger pin before it stops the thread that fills the readings' queue, which
    # may read once more: that read is a failed one (ignored), not an AttributeError raised in the thread.
    assert all(ray._read() is None for ray in sensors.rays)


# ----------------------------------------------------------------------------- pose


def test_dead_reckoning_is_the_arena_kernel():
    from tdlab.envs import robot as kernel

    import numpy as np

    config = RobotConfig()
    reckoning = DeadReckoning(config.start, config.moves)
    state = np.array(config.start, dtype=float)
    params = kernel.make_params()
    for a in [0, 1, 1, 2, 0, 0, 2, 2, 2, 1] * 5:
        kernel.step(params, state, a)
        reckoning.commanded(("forward", "left", "right")[a])
        assert reckoning.current() == pytest.approx(tuple(state), abs=1e-9)
    obs = np.zeros(5)
    kernel.observe(params, state, obs)
    assert observation(obs[:3], reckoning.current(), config.target_point)[3:] == pytest.approx(obs[3:], abs=1e-4)


def test_external_pose_from_a_fifo_newest_line_wins_and_goes_stale(tmp_path):
    fifo = tmp_path / "pose"
    os.mkfifo(fifo)
    now = [100.0]
    pose = ExternalPose(str(fifo), max_age_ms=200, clock=lambda: now[0])
    writer = os.open(fifo, os.O_WRONLY)
    try:
        with pytest.raises(PoseError, match="no pose received yet"):
            pose.current()
        os.write(writer, b'{"x": 1, "y": 2, "heading": 3}\n{"x": 4, "y": 5, "heading": 6}\nnot json\n{"x": 7,')
        assert pose.current() == (4.0, 5.0, 6.0) and pose.bad_lines == 1
        os.write(writer, b' "y": 8, "heading": 9}\n')
        assert pose.current() == (7.0, 8.0, 9.0)
        now[0] += 0.25
        with pytest.raises(PoseError, match="250 ms old"):
            pose.current()
    finally:
        os.close(writer)
        pose.close()


def test_the_documented_frame_example():
    """docs/robot-hardware.md's example frame, byte for byte."""
    body = frames.pack_body(frames.COMMAND, 258, frames.command_payload(1, 100), 7)
    assert body.hex(" ") == "02 01 00 07 01 02 01 00 64 15 de"
    wire = bytes([frames.DELIMITER]) + frames.encode(frames.COMMAND, 258, frames.command_payload(1, 100), 7)
    assert wire.hex(" ") == "00 03 02 01 05 07 01 02 01 04 64 15 de 00"
    assert wire.hex(" ") in (Path(__file__).resolve().parents[1] / "docs" / "robot-hardware.md").read_text()


def test_a_pose_feed_that_falls_silent_ends_in_a_safe_stop(trained, tmp_path):
    feed = tmp_path / "pose.jsonl"
    feed.write_text('{"x": 700, "y": 500, "heading": 0}\n')  # one pose, then the tracker dies
    config = tmp_path / "robot.json"
    config.write_text(json.dumps({"pose": {"source": "external", "external": str(feed), "max_age_ms": 30},
                                  **THREE_RAYS}))
    log = tmp_path / "steps.jsonl"
    status = emulated_drive.main([str(trained["file"]), "--robot", "sim", "--rate", "50", "--config", str(config),
                                "--log", str(log)])
    assert status == device_drive.POSE == 7
    steps, summary = steps_of(log), summary_of(log)
    assert steps[0]["action"] == trained["actions"][0] and steps[0]["pose"] == [700, 500, 0]
    held = [s for s in steps if s["pose"] is None]
    assert len(held) == 2 and all(s["code"] == 5 and s["action"] is None for s in held)  # the 3rd ends the drive
    assert summary["outcome"] == "pose-lost" and summary["fault_kinds"] == {"pose": 3}
    assert summary["stop_acknowledged"]


class BootingSim(SimLink):
    """The sim robot that ignores everything for its first ``boot_s`` seconds (an Uno reset by the port opening)."""

    def __init__(self, config, boot_s):
        super().__init__(config)
        self.awake_at = time.monotonic() + boot_s

    def _send(self, body):
        if time.monotonic() >= self.awake_at:
            super()._send(body)


def test_the_drive_waits_for_a_booting_robot_then_gives_up_with_a_link_failure():
    config = RobotConfig()
    link = BootingSim(config, boot_s=0.4)
    waited = link.wait_ready(3000)
    assert 400 <= waited < 3000 and link.counters["unanswered"] == 0 and link.counters["startup_ms"] == waited
    assert link.sense().acked_seq == (link.seq - 1) & 0xFFFF
    never = BootingSim(config, boot_s=1e9)
    started = time.monotonic()
    with pytest.raises(LinkError, match="config.link.startup_ms"):
        never.wait_ready(300)
    assert 0.3 <= time.monotonic() - started < 3


# ----------------------------------------------------------------------------- a step slower than its period


class SlowPolicy:
    """A policy that takes ``seconds`` to decide on the steps in ``slow`` (every step when None)."""

    def __init__(self, policy, seconds, slow=None):
        self.policy, self.seconds, self.slow, self.calls = policy, seconds, slow, 0
        self.action_names, self.tabular = policy.action_names, policy.tabular

    def act(self, obs):
        self.calls += 1
        if self.slow is None or self.calls in self.slow:
            time.sleep(self.seconds)
        return self.policy.act(obs)

    def state_index(self, obs):
        return self.policy.state_index(obs)


def test_steps_that_overrun_their_period_are_faults_and_end_the_drive(trained, tmp_path):
    config = RobotConfig(THREE_RAYS)
    link = RecordingSim(config)
    sensors, pose = parts(config, link)
    log = tmp_path / "steps.jsonl"
    result = drive(SlowPolicy(trained["policy"], 0.06), link, sensors, pose, config, rate=50, log=StepLog(str(log)))
    assert (result.name, result.status) == ("overruns", device_drive.EXIT_STATUS["overruns"]) == ("overruns", 8)
    steps = [json.loads(line) for line in log.read_text().splitlines()[:-1]]
    assert all(s["overrun_ms"] > 20 for s in steps)
    assert [s["code"] for s in steps if "event" not in s] == [config.hold_code] * (config.max_faults - 1)
    assert result.summary["fault_kinds"] == {"overrun": config.max_faults}
    assert link.codes == [config.hold_code] * (config.max_faults - 1) + [config.stop_code]


def test_one_overrun_holds_one_step_and_the_drive_goes_on(trained, tmp_path):
    config = RobotConfig(THREE_RAYS)
    link = RecordingSim(config)
    sensors, pose = parts(config, link)
    result = drive(SlowPolicy(trained["policy"], 0.06, slow={2}), link, sensors, pose, config, rate=50, steps=5)
    assert result.name == "steps" and result.summary["faults"] == 1
    assert result.summary["fault_kinds"] == {"overrun": 1}
    assert link.codes[1] == config.hold_code and link.codes[2] != config.hold_code


# ----------------------------------------------------------------------------- how the drive knows it arrived


def test_only_an_external_pose_confirms_the_target_dead_reckoning_does_not(trained, tmp_path):
    config = RobotConfig(THREE_RAYS)
    feed = tmp_path / "pose.jsonl"
    feed.write_text('{"x": 60, "y": 60, "heading": 0}\n')  # a tracker sees the robot inside the target zone
    link = RecordingSim(config)
    sensors, _ = parts(config, link)
    seen = drive(trained["policy"], link, sensors, ExternalPose(str(feed), max_age_ms=60000), config, rate=250)
    assert (seen.name, seen.status) == ("target", 0) and seen.summary["pose_source"] == "external"
    assert link.codes == [config.stop_code]  # arrived before any motion; the stop is still sent
    link = RecordingSim(config)
    sensors, _ = parts(config, link)
    reckoned = drive(trained["policy"], link, sensors, DeadReckoning([60, 60, 0], config.moves), config, rate=250)
    assert (reckoned.name, reckoned.status) == ("target-dead-reckoning", 9)
    assert reckoned.detail.startswith("target reached by dead reckoning (unconfirmed)")
    assert reckoned.summary["pose_source"] == "dead_reckoning" and link.codes == [config.stop_code]
    assert not link.robot.reached_target  # the emulated car is still at its start: the claim was only a claim
