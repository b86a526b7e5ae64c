"""Benchmark: the robot's drive loop (issue 8), per step, against the bare policy decision.

One run measures and prints, on the policy of the ``robot-collision-avoidance``
preset (trained here at 2 seeds, or ``--policy FILE``), driving from the
thesis start to the target (about 176 steps) again and again:

1. **reference**: ``Policy.act`` alone on the observations of that drive
   (the least any drive loop must do per step);
2. **sim**: ``tdlab.device.drive.drive`` with the in-process sim robot at an
   unlimited rate: the full loop (pose, a SENSE and a COMMAND frame through the
   firmware model and the arena kernel, dead reckoning, the step log written
   to a file);
3. **serial**: the same loop over a pseudo-terminal to ``tdlab emulate-robot``
   (another process): framing, COBS, crc, two round trips per step, the
   emulator's work included;

then steps per second, the ratio of each to the reference, the command
latency (median, 95th percentile) over the serial line, and the machine.
The robot needs 5 steps per second (200 ms motions); these figures say how
much headroom the loop leaves.  Timings are wall-clock and the machine may be
shared: the script prints the load average before and after.

Usage (from the repository root)::

    .venv/bin/python benchmarks/bench_drive_loop.py [--repeat 3] [--policy policy.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import select
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def machine() -> str:
    cpu = "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, {platform.system()}"


def train_policy(folder: Path) -> Path:
    import tdlab
    from tdlab.agent import load_agent
    from tdlab.export import export_policy

    run = folder / "run"
    tdlab.run("robot-collision-avoidance", seeds=2).save(run, plots=False)
    for k in range(2):
        agent = load_agent(run, k)
        env = agent.make_env()
        obs, _ = env.reset(seed=0)
        while True:
            obs, _, terminated, truncated, info = env.step(agent.act(obs))
            if terminated or truncated:
                break
        if info["success"]:
            export_policy(run, k, folder / "policy.json")
            return folder / "policy.json"
    raise SystemExit("no agent of the preset at 2 seeds reached the target")


def drive_once(policy, log_path: Path, link_factory):
    from tdlab.device.config import RobotConfig
    from tdlab.device.drive import drive
    from tdlab.device.pose import DeadReckoning
    from tdlab.device.sensors import LinkSensors
    from tdlab.device.steplog import StepLog

    config = RobotConfig()
    link = link_factory(config)
    sensors = LinkSensors(link, 3, config.units_per_metre, config.ray_range, 1e9)
    log = StepLog(str(log_path))
    started = time.perf_counter()
    outcome = drive(policy, link, sensors, DeadReckoning(config.start, config.moves), config, rate=1e9, log=log)
    seconds = time.perf_counter() - started
    log.close()
    link.close()
    assert outcome.name == "target", outcome.detail
    return outcome.summary["steps"], seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", help="a robot policy file (default: train the preset at 2 seeds)")
    parser.add_argument("--repeat", type=int, default=3, help="drives per measurement (the fastest is reported)")
    args = parser.parse_args()

    from tdlab import runtime
    from tdlab.device.links import SerialLink
    from tdlab.emulator.sim_link import SimLink

    from tdlab._compile_cache import source_fingerprint

    print(f"machine: {machine()}")
    print(f"tdlab source fingerprint: {source_fingerprint(Path(runtime.__file__).parent)}")
    print(f"load average before: {os.getloadavg()}")
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        policy_file = Path(args.policy) if args.policy else train_policy(folder)
        policy = runtime.Policy.load(policy_file)

        # sim: the full loop in-process
        sim_runs = [drive_once(policy, folder / f"sim{i}.jsonl", lambda c: SimLink(c)) for i in range(args.repeat)]
        steps = sim_runs[0][0]
        observations = [json.loads(line)["observation"] for line in (folder / "sim0.jsonl").read_text().splitlines()
                        if '"observation"' in line and '"event"' not in line]

        # reference: the decision alone, on the same observations
        reference = []
        for _ in range(args.repeat):
            started = time.perf_counter()
            for _ in range(20):
                for obs in observations:
                    policy.act(obs)
            reference.append((time.perf_counter() - started) / 20)

        # serial: over a pseudo-terminal to the emulator process
        emulator = subprocess.Popen([sys.executable, "-m", "tdlab.cli", "emulate-robot"], stdout=subprocess.PIPE,
                                    text=True)
        try:
            ready, _, _ = select.select([emulator.stdout], [], [], 300)
            assert ready, "the emulator did not start"
            device = emulator.stdout.readline().strip()
            serial_runs, latencies = [], []
            for i in range(args.repeat):
                # each drive starts the emulated car where the last ended: restart it for a fresh arena
                if i:
                    emulator.send_signal(signal.SIGTERM)
                    emulator.wait(timeout=60)
                    emulator = subprocess.Popen([sys.executable, "-m", "tdlab.cli", "emulate-robot"],
                                                stdout=subprocess.PIPE, text=True)
                    select.select([emulator.stdout], [], [], 300)
                    device = emulator.stdout.readline().strip()
                log = folder / f"serial{i}.jsonl"
                serial_runs.append(drive_once(policy, log, lambda c: SerialLink(device, 115200, c.ack_timeout_ms,
                                                                                c.retries, c.stop_code)))
                latencies += [json.loads(line)["latency_ms"] for line in log.read_text().splitlines()
                              if '"latency_ms"' in line]
        finally:
            emulator.send_signal(signal.SIGTERM)
            emulator.wait(timeout=60)

    best_ref = min(reference)
    best_sim = min(s for _, s in sim_runs)
    best_serial = min(s for _, s in serial_runs)
    print(f"drive: {steps} steps from the thesis start to the target; best of {args.repeat}")
    print(f"reference  Policy.act alone   {steps / best_ref:12,.0f} steps/s  ({1e6 * best_ref / steps:8.1f} µs/step)")
    print(f"sim        full loop          {steps / best_sim:12,.0f} steps/s  ({1e6 * best_sim / steps:8.1f} µs/step)"
          f"  = {best_sim / best_ref:6.1f} × the reference")
    print(f"serial     loop over a pty    {steps / best_serial:12,.0f} steps/s  "
          f"({1e6 * best_serial / steps:8.1f} µs/step)  = {best_serial / best_ref:6.1f} × the reference")
    latencies.sort()
    print(f"serial command latency: median {statistics.median(latencies):.3f} ms, "
          f"95th percentile {latencies[int(0.95 * (len(latencies) - 1))]:.3f} ms over {len(latencies)} commands")
    print(f"the robot needs 5 steps/s: the serial loop leaves {steps / best_serial / 5:,.0f}× headroom here")
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
