"""End to end over a serial line: a trained policy drives the emulated robot to the target; faults fail safe."""

from __future__ import annotations

import json
import select
import signal
import subprocess
import sys
import time

import pytest

import tdlab
from tdlab.agent import load_agent
from tdlab.device import drive as device_drive
from tdlab.emulator import drive as emulated_drive
from tdlab.export import export_policy
from tdlab.results.results import Results

STARTUP_TIMEOUT = 180  # a cold numba cache compiles the arena kernel first


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """The robot-collision-avoidance preset at 2 seeds, and an agent whose greedy episode reaches the target."""
    directory = tmp_path_factory.mktemp("robot") / "run"
    tdlab.run("robot-collision-avoidance", seeds=2).save(directory, plots=False)
    test_phase = Results.load(directory).episodes.query("phase == 'test'")
    for k in range(2):
        agent = load_agent(directory, k)
        actions, success = greedy_episode(agent)
        if success:
            # The run's own greedy test phase (100 episodes from the same start) took this very path.
            mine = test_phase[test_phase["agent"] == k]
            assert len(mine) == 100 and (mine["length"] == len(actions)).all() and mine["success"].all()
            policy = directory.parent / f"policy{k}.json"
            export_policy(directory, k, policy)
            return {"run": directory, "agent": k, "policy": policy, "actions": actions}
    pytest.fail("no agent of the preset at 2 seeds reached the target in its greedy test")


def greedy_episode(agent):
    """The actions of tdlab's greedy test episode (ε = 0) on the simulated arena, and whether it arrived."""
    env = agent.make_env()
    obs, _ = env.reset(seed=0)
    actions = []
    while True:
        a = agent.act(obs)
        actions.append(a)
        obs, _, terminated, truncated, info = env.step(a)
        if terminated or truncated:
            return actions, bool(info["success"])


class Emulator:
    """``tdlab emulate-robot`` in a child process; ``device`` is the path it printed first."""

    def __init__(self, tmp_path, *options):
        if "--rays" not in options:  # the preset's 3 rays, as the policies and configurations here
            options = ("--rays", "-60,0,60", *options)
        self.log_path = tmp_path / "emulator.jsonl"
        self.process = subprocess.Popen([sys.executable, "-m", "tdlab.cli", "emulate-robot", "--log",
                                         str(self.log_path), *options], stdout=subprocess.PIPE,
                                        stderr=subprocess.PIPE, text=True)
        ready, _, _ = select.select([self.process.stdout], [], [], STARTUP_TIMEOUT)
        assert ready, "the emulator printed no device path"
        self.device = self.process.stdout.readline().strip()
        assert self.device.startswith("/dev/"), (self.device, self.process.stderr.read())

    def stop(self) -> list:
        self.process.send_signal(signal.SIGTERM)
        self.process.wait(timeout=60)
        assert self.process.returncode == 0, self.process.stderr.read()
        return self.events()

    def events(self) -> list:
        return [json.loads(line) for line in self.log_path.read_text().splitlines()]


def read_log(path) -> tuple[list, dict]:
    """The step lines (without the closing event line, e.g. ``{"event": "target", …}``) and the summary."""
    lines = [json.loads(line) for line in path.read_text().splitlines()]
    assert "summary" in lines[-1]
    return [line for line in lines[:-1] if "event" not in line], lines[-1]["summary"]


def run_drive(policy, device, log, *options) -> int:
    return emulated_drive.main([str(policy), "--robot", f"serial:{device}@115200", "--log", str(log), *options])


def patient_config(tmp_path, ack_timeout_ms=110, retries=3):
    """Longer answer timeouts than the default (still inside the 500 ms watchdog), for a loaded test machine.

    With the preset's 3 rays (the default configuration is the thesis robot's 5 sensors; the emulator's default
    rays are the preset's).
    """
    path = tmp_path / "robot.json"
    path.write_text(json.dumps({"link": {"ack_timeout_ms": ack_timeout_ms, "retries": retries},
                                "sensors": {"rays": [-60, 0, 60]}}))
    return str(path)


def test_the_trained_policy_drives_the_emulated_robot_to_the_target(trained, tmp_path):
    emulator = Emulator(tmp_path)
    try:
        log = tmp_path / "steps.jsonl"
        result = subprocess.run([sys.executable, "-m", "tdlab.cli", "drive", str(trained["policy"]), "--robot",
                                 f"serial:{emulator.device}", "--rate", "100", "--log", str(log),
                                 "--config", patient_config(tmp_path)],
                                capture_output=True, text=True, timeout=600)
    finally:
        events = emulator.stop()
    # Only dead reckoning says the car arrived: the drive reports it unconfirmed, with its own status.
    assert result.returncode == device_drive.EXIT_STATUS["target-dead-reckoning"], result.stderr
    steps, summary = read_log(log)
    # The same agent, the same path: every action of tdlab's greedy test, in order, then the target.
    assert [s["action"] for s in steps] == trained["actions"]
    assert summary["outcome"] == "target-dead-reckoning" and summary["steps"] == len(trained["actions"])
    assert summary["faults"] == 0 and summary["stop_acknowledged"]
    # The emulator ran each command once, moved its car into the target zone, and got the stop last.
    commands = [e for e in events if e["event"] == "command"]
    assert [e["code"] for e in commands] == [s["code"] for s in steps] + [0]
    assert any(e["event"] == "target" for e in events)
    assert commands[-1]["status"] == "stopped"
    # The dead-reckoned pose is the emulated car's pose.
    assert summary["pose"] == pytest.approx(commands[-2]["pose"], abs=1e-6)
    for step in steps:
        assert set(step) >= {"t", "raw", "faults", "observation", "state", "action", "code", "latency_ms", "pose"}


def test_a_configuration_whose_rays_are_not_the_robots_sensors_is_refused_at_the_handshake(trained, tmp_path):
    """The robot names its sensors when the session opens: 3 configured rays against its 5 is exit 2, no step."""
    emulator = Emulator(tmp_path, "--rays", "-90,-45,0,45,90")  # the firmware's default build
    try:
        log = tmp_path / "steps.jsonl"
        status = run_drive(trained["policy"], emulator.device, log, "--config", patient_config(tmp_path))
    finally:
        events = emulator.stop()
    assert status == device_drive.BAD_INPUT
    assert not log.exists()  # a refused start writes no file
    assert not [e for e in events if e["event"] == "command" and e["code"] != 0]  # it never moved


def test_a_silent_robot_ends_the_drive_within_one_watchdog_period(trained, tmp_path):
    emulator = Emulator(tmp_path, "--fault", "silent-after:20")
    try:
        log = tmp_path / "steps.jsonl"
        status = run_drive(trained["policy"], emulator.device, log, "--rate", "100", "--config",
                           patient_config(tmp_path, ack_timeout_ms=50))
        time.sleep(1.0)  # the emulator's watchdog: 500 ms after the last command it received
    finally:
        events = emulator.stop()
    assert status == device_drive.EXIT_STATUS["link-failure"] == 5
    steps, summary = read_log(log)
    assert summary["outcome"] == "link-failure" and len(steps) == 20
    assert summary["since_last_answer_ms"] < 500  # noticed before the robot's own watchdog would fire
    assert not summary["stop_acknowledged"]
    kinds = [e["event"] for e in events]
    silent_at = kinds.index("silent")
    last_command = [e for e in events if e["event"] == "command"][-1]
    stops = [e for e in events[silent_at:] if e["event"] == "watchdog-stop"]
    assert len(stops) == 1  # the servos stopped by themselves, once
    # 500 ms on the robot's millisecond clock after the last command (its log times are finer: allow 2 ms)
    assert stops[0]["t"] - last_command["t"] >= 0.5 - 0.002
    assert [e for e in events if e["event"] == "command"][20:] == []  # nothing received after going silent


def test_corrupted_frames_are_refused_counted_and_never_acted_on(trained, tmp_path):
    # At 10% of frames corrupted each way, a try fails about one time in five: allow 8 tries of 60 ms
    # (still inside the 500 ms watchdog).
    config = patient_config(tmp_path, ack_timeout_ms=60, retries=7)
    emulator = Emulator(tmp_path, "--fault", "corrupt:0.1", "--seed", "3")
    try:
        log = tmp_path / "steps.jsonl"
        status = run_drive(trained["policy"], emulator.device, log, "--rate", "100", "--config", config)
    finally:
        events = emulator.stop()
    steps, summary = read_log(log)
    corrupted_in = sum(e["event"] == "corrupted" and e["direction"] == "in" for e in events)
    corrupted_out = sum(e["event"] == "corrupted" and e["direction"] == "out" for e in events)
    assert corrupted_in > 5 and corrupted_out > 5
    # The robot refused every frame corrupted on the way in; the computer every one on the way out.
    assert sum(e["event"] == "rejected" for e in events) == corrupted_in
    assert summary["link"]["rejected"] >= corrupted_out - summary["link"]["stale_answers"] > 0
    assert summary["link"]["retries"] > 0 and summary["robot_rejected"] > 0
    # Nothing was run twice or made up: the robot ran exactly the commands of the step log, in order,
    # so the drive took tdlab's greedy path to the target.
    executed = [e for e in events if e["event"] == "command" and e["status"] != "duplicate"]
    assert len({e["seq"] for e in executed}) == len(executed)
    assert [e["code"] for e in executed] == [s["code"] for s in steps] + [0]
    assert status == device_drive.EXIT_STATUS["target-dead-reckoning"]
    assert [s["action"] for s in steps] == trained["actions"]


def test_a_stuck_sensor_ends_in_a_safe_stop(trained, tmp_path):
    emulator = Emulator(tmp_path, "--fault", "sensor-stuck:15")
    try:
        log = tmp_path / "steps.jsonl"
        status = run_drive(trained["policy"], emulator.device, log, "--rate", "50", "--config",
                           patient_config(tmp_path))
    finally:
        events = emulator.stop()
    assert status == device_drive.EXIT_STATUS["sensor-faults"] == 6
    steps, summary = read_log(log)
    assert summary["outcome"] == "sensor-faults" and summary["fault_kinds"].get("stale", 0) >= 2
    faulty = [s for s in steps if any(s["faults"])]
    assert faulty and all(s["code"] == 5 and s["action"] is None for s in faulty)  # held still, never acted on
    assert all(f is None for s in faulty for f in s["faults"][1:])  # only ray 1 froze
    codes = [e["code"] for e in events if e["event"] == "command"]
    assert codes[-1] == 0 and summary["stop_acknowledged"]
    assert any(e["event"] == "sensor-stuck" for e in events)


def test_emulator_refuses_bad_options(tmp_path):
    from typer.testing import CliRunner

    from tdlab.cli import app

    existing = tmp_path / "taken.jsonl"
    existing.write_text("mine\n")
    for options, message in ((["--fault", "melt:3"], "--fault melt:3"), (["--fault", "corrupt:2"], "probability"),
                             (["--fault", "silent-after:x"], "a count N"), (["--start", "1,2"], "--start 1,2"),
                             (["--start", "5,5,0"], "touches a wall"), (["--rays", "0,up"], "--rays"),
                             (["--map", str(tmp_path / "nowhere.yaml")], "--map"),
                             (["--log", str(existing)], "exists")):
        result = CliRunner().invoke(app, ["emulate-robot", *options])
        assert result.exit_code == 2, (options, result.output)
        assert message in result.output and "Traceback" not in result.output, (options, result.output)
    assert existing.read_text() == "mine\n"
