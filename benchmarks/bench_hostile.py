"""How fast hostile input is refused, and how well the run's memory estimate matches what it uses.

Two measurements, each against a plain reference in the same run:

1. **Refusal time.**  An alias bomb of 9 levels (≈ 400 bytes, 9⁹ ≈ 3.9·10⁸
   values) is refused by tdlab's bounded reader; the reference is plain
   ``yaml.safe_load`` (CSafeLoader) of the same bomb one level smaller
   (9⁸ ≈ 4.3·10⁷ values; the full one takes minutes and gigabytes), followed by
   a ``repr`` of it as an error message would.  Also timed: ``tdlab run
   cartpole-exploration --seeds 100000000`` in-process (refused by the budget)
   against building 1,000 of its agents (what the run would have started with).
2. **Memory estimate.**  Studies of several shapes run in child processes;
   each reports the peak resident memory above the one after ``import tdlab``
   (``VmHWM`` − ``VmRSS``) for prepare + execute + the run folder's tables, and
   the estimate of :mod:`tdlab.experiment.budget`.  The ratio estimate / measured
   should be ≥ 1 (an upper estimate) and not far above.

Run from the repository root: ``.venv/bin/python benchmarks/bench_hostile.py``.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
import time

ALIAS_LEVELS = 9


def alias_bomb(levels: int) -> str:
    names = [chr(ord("a") + i) for i in range(levels)]
    lines = [f"a: &a [{', '.join(['x'] * 9)}]"]
    for prev, name in zip(names, names[1:]):
        lines.append(f"{name}: &{name} [{', '.join([f'*{prev}'] * 9)}]")
    return "\n".join(lines) + f"\nname: *{names[-1]}\n"


def proc_status_mib(field: str) -> float:
    with open("/proc/self/status") as handle:
        for line in handle:
            if line.startswith(field + ":"):
                return int(line.split()[1]) / 1024
    return float("nan")


def best_of(fn, repeat: int = 3) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def refusal_times() -> None:
    import yaml

    from tdlab.errors import UserError
    from tdlab.reading import STUDY_LIMITS, load_yaml

    bomb = alias_bomb(ALIAS_LEVELS)

    def tdlab_refuses():
        try:
            load_yaml(bomb, "bomb.yaml", STUDY_LIMITS)
        except UserError:
            return
        raise AssertionError("the bomb was read")

    smaller = alias_bomb(ALIAS_LEVELS - 1)

    def plain_reads_smaller():
        data = yaml.load(smaller, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
        return len(repr(data["name"]))

    ours = best_of(tdlab_refuses)
    plain = best_of(plain_reads_smaller, repeat=1)
    print(f"alias bomb ({len(bomb)} bytes, 9^{ALIAS_LEVELS} values): tdlab refuses in {ours * 1e3:.2f} ms; "
          f"plain safe_load + repr of the 9^{ALIAS_LEVELS - 1} bomb takes {plain:.2f} s; ratio {plain / ours:,.0f}×")

    import re

    from tdlab.reading import json_depth_exceeds

    hostile = '"\\' * 20_000  # 40,000 characters built to make a string pattern backtrack
    backtracking = re.compile(r'"(?:[^"\\]|\\.)*"', re.DOTALL)
    ours = best_of(lambda: json_depth_exceeds(hostile, 8))
    plain = best_of(lambda: backtracking.sub("0", hostile), repeat=1)
    print(f"JSON depth check on {len(hostile):,} characters of '\"\\' (policy and map files): {ours * 1e3:.2f} ms; "
          f"the usual string pattern takes {plain:.2f} s on them (quadratic); ratio {plain / ours:,.0f}×")
    big = '"\\' * 4_000_000
    print(f"  the same check on {len(big) / 2**20:.0f} MiB of them: {best_of(lambda: json_depth_exceeds(big, 8)):.2f} s")

    from tdlab.api import prepare
    from tdlab.engine import build_agents
    from tdlab.experiment.study import apply_overrides, expand, read_study

    def tdlab_refuses_seeds():
        try:
            prepare("cartpole-exploration", seeds=100_000_000)
        except UserError:
            return
        raise AssertionError("the run was prepared")

    raw = apply_overrides(read_study("cartpole-exploration"), {"seeds": 250})
    _, configurations = expand(raw)
    ours = best_of(tdlab_refuses_seeds)
    plain = best_of(lambda: build_agents(configurations), repeat=1)
    print(f"--seeds 100000000 on cartpole-exploration: refused in {ours * 1e3:.0f} ms; building the first "
          f"1,000 of its 4·10⁸ agents takes {plain * 1e3:.0f} ms (ratio {plain / ours:.1f}×; all of them would take "
          f"≈ {plain * 4e5 / 3600:.0f} h before the first step)")


STUDIES = {
    "tabular 1,000 agents × 10,000 states, 200 episodes": dict(
        name="m1", env={"id": "CartPole-v0"},
        features={"kind": "bins", "bins": [10, 10, 10, 10], "low": [-2.4, -3, -0.21, -3], "high": [2.4, 3, 0.21, 3]},
        learner={"kind": "tabular", "alpha": 0.1, "gamma": 0.99}, episodes=200, seeds=1000),
    "tabular 20 agents × 10,000 states, 4 snapshots, 500 episodes": dict(
        name="m2", env={"id": "CartPole-v0"},
        features={"kind": "bins", "bins": [10, 10, 10, 10], "low": [-2.4, -3, -0.21, -3], "high": [2.4, 3, 0.21, 3]},
        learner={"kind": "tabular", "alpha": 0.1, "gamma": 0.99}, episodes=500, seeds=20,
        snapshots=[0, 1, "half", "end"]),
    "linear 200 agents × 400 units, 300 episodes (cap 100)": dict(
        name="m3", env={"id": "CartPole-v1", "max_episode_steps": 100},
        features={"kind": "random_units", "scales": [5, 2, 1, 0.5], "units_per_scale": 100},
        learner={"kind": "linear", "alpha": 0.002, "gamma": 0.99}, episodes=300, seeds=200, test_episodes=10),
    "records-heavy: 2,000 agents × 2,000 episodes (chain)": dict(
        name="m4", env={"id": "tdlab/Chain-v0", "n_states": 5, "max_episode_steps": 20},
        features={"kind": "discrete"}, learner={"kind": "tabular", "alpha": 0.5, "gamma": 0.9},
        episodes=2000, seeds=2000),
}


def memory_child(name: str) -> None:
    from tdlab.api import execute, prepare

    base = proc_status_mib("VmRSS")
    prepared = prepare(STUDIES[name])
    results = execute(prepared)
    peak = proc_status_mib("VmHWM")
    print(json.dumps(dict(estimate_mib=prepared.budget.memory_bytes / 2**20, peak_above_import_mib=peak - base,
                          agents=len(prepared.agents), steps=results.run["agent_steps"],
                          parts={p.name: round(p.bytes / 2**20, 1) for p in prepared.budget.memory})))


def memory_estimates() -> None:
    print("\nmemory estimate vs peak RSS above import (child process per study; prepare + execute + tables):")
    for name in STUDIES:
        proc = subprocess.run([sys.executable, os.path.abspath(__file__), "--memory-child", name],
                              capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            raise RuntimeError(proc.stderr)
        r = json.loads(proc.stdout.strip().splitlines()[-1])
        ratio = r["estimate_mib"] / max(r["peak_above_import_mib"], 1e-9)
        print(f"  {name}: estimate {r['estimate_mib']:.1f} MiB, measured {r['peak_above_import_mib']:.1f} MiB, "
              f"ratio {ratio:.2f} ({r['parts']})")


def main() -> None:
    if len(sys.argv) == 3 and sys.argv[1] == "--memory-child":
        memory_child(sys.argv[2])
        return
    with tempfile.TemporaryDirectory():
        print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}")
        refusal_times()
        memory_estimates()


if __name__ == "__main__":
    main()
