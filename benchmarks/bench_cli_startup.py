"""Benchmark: the CPU seconds of commands that only answer (``--help``, ``presets``) or refuse an input.

Each command runs as a fresh ``python -m tdlab.cli`` process, ``--repeat``
times; its CPU time (user + system, from ``os.wait4``) is the best of the
repeats, the steadier figure on a shared machine.  In the same run, two plain
references: an empty interpreter (``python -c pass``) and one that only
imports the CLI's own libraries (typer, rich, pydantic, PyYAML), which is the
floor any typer command with a pydantic schema pays, and ``import gymnasium``,
what a refused ``env.id`` that is none of tdlab's compiled environments needs
(a lookup in Gymnasium's registry).  The goal (issue 21): every command here at
most 0.4 CPU-seconds.

Usage (from the repository root)::

    .venv/bin/python benchmarks/bench_cli_startup.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_linear_cartpole import cpu_model  # noqa: E402


def cpu_seconds(argv: list[str], cwd: str) -> float:
    """User + system CPU seconds of one run of ``argv`` (its output discarded)."""
    process = subprocess.Popen(argv, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, _, usage = os.wait4(process.pid, 0)
    return usage.ru_utime + usage.ru_stime


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=5, help="runs of each command (the best is shown)")
    args = parser.parse_args(argv)
    folder = tempfile.mkdtemp(prefix="tdlab-bench-cli-")
    bad = Path(folder) / "bad.yaml"
    bad.write_text("name: bad\nepisodes: true\n")
    unknown_env = Path(folder) / "unknown-env.yaml"
    unknown_env.write_text("name: unknown-env\nenv: {id: NoSuchEnv-v0, max_episode_steps: 50}\n"
                           "learner: {kind: tabular, alpha: 0.1, gamma: 0.9}\nepisodes: 10\n"
                           "features: {kind: bins, bins: [4], low: [0], high: [1]}\n")
    python = [sys.executable]
    cli = python + ["-m", "tdlab.cli"]
    commands = {
        "python -c pass (reference)": python + ["-c", "pass"],
        "import typer, rich, pydantic, yaml (reference)": python + ["-c", "import typer, rich, pydantic, yaml"],
        "tdlab --help": cli + ["--help"],
        "tdlab presets": cli + ["presets"],
        "tdlab run --help": cli + ["run", "--help"],
        "tdlab run BAD.yaml (refused)": cli + ["run", str(bad)],
        "tdlab run PRESET --set learner.alpha=x (refused)": cli + ["run", "mountaincar", "--set", "learner.alpha=x"],
        "tdlab run PRESET --out . (refused)": cli + ["run", "mountaincar", "--out", "."],
        "tdlab plot NOT-A-RUN (refused)": cli + ["plot", folder],
        "tdlab run UNKNOWN-ENV.yaml (refused: env.id)": cli + ["run", str(unknown_env)],
        "tdlab run PRESET --seeds 10^8 (refused: memory)": cli + ["run", "cartpole-exploration", "--seeds", "100000000"],
        "tdlab run PRESET --set features.bins=… (refused: memory)": cli + [
            "run", "cartpole-exploration", "--seeds", "1", "--set", "features.bins=[1000, 1000, 1000, 1000]"],
        "import gymnasium (reference)": python + ["-c", "import gymnasium"],
    }
    print(f"CPU: {cpu_model()}, {os.cpu_count()} cores; load average {os.getloadavg()[0]:.2f}; "
          f"best of {args.repeat} runs")
    print(f"{'command':<58} {'CPU s':>7}")
    for name, command in commands.items():
        best = min(cpu_seconds(command, folder) for _ in range(args.repeat))
        print(f"{name:<58} {best:7.3f}")


if __name__ == "__main__":
    main()
