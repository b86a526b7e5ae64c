"""Benchmark: the cold compile of every preset's kernels, and the warm start-up of a second run.

For each preset, in a fresh numba cache folder (``NUMBA_CACHE_DIR`` pointed at
a new temporary folder, so nothing is shared with tdlab's own cache or with
another preset), the script runs ``tdlab run PRESET --set seeds=1
--set episodes=2 --set test_episodes=1 --no-plots`` twice as a subprocess
(``python -m tdlab.cli``):

1. **cold**: the first run assembles the preset's kernels and compiles them
   (and every compiled part they call), and writes them into the cache;
2. **warm**: the second run loads them from the cache.

Printed per preset: the number of kernels (assembled modules in the cache's
``kernels`` folder); the **compile CPU**, the cold command's user + sys CPU
seconds minus the warm command's (both from ``os.wait4`` of the child: the
work compiling costs, steadier than wall time on a shared machine); the
``compile_seconds`` of both runs' ``run.json`` (wall time before the
simulation starts: on a busy machine it is high); and both commands' CPU
seconds.  ``--repeat N`` runs each preset N times (each in a fresh cache) and
reports the smallest compile CPU.

Usage (from the repository root)::

    .venv/bin/python benchmarks/bench_compile.py
    .venv/bin/python benchmarks/bench_compile.py --presets cartpole-exploration mountaincar --repeat 3
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_linear_cartpole import cpu_model, start_session  # noqa: E402


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--presets", nargs="*", default=None, help="presets to measure (default: all)")
    p.add_argument("--repeat", type=int, default=1, help="cold + warm pairs per preset, each in a fresh cache; "
                   "the pair with the smallest compile CPU is reported")
    return p.parse_args(argv)


#: What else a preset needs to run at two episodes (its snapshots are later episodes).
SMALL_RUN = {"sb-mountain-car-tiles-cost-to-go": ["--set", "snapshots=[1]"]}


def run_once(preset: str, cache: Path, out: Path) -> dict:
    """One small run: its command's wall and CPU seconds, and ``compile_seconds`` from run.json."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    started = time.perf_counter()
    child = subprocess.Popen([sys.executable, "-m", "tdlab.cli", "run", preset, "--set", "seeds=1",
                              "--set", "episodes=2", "--set", "test_episodes=1", *SMALL_RUN.get(preset, []),
                              "--no-plots", "--out", str(out), "--force"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    stderr = child.stderr.read()
    _, status, usage = os.wait4(child.pid, 0)
    child.returncode = os.waitstatus_to_exitcode(status)
    wall = time.perf_counter() - started
    if child.returncode != 0:
        raise SystemExit(f"{preset}: tdlab run failed ({child.returncode}): {stderr.decode()[-2000:]}")
    run = json.loads((out / "run.json").read_text())
    return dict(wall=wall, cpu=usage.ru_utime + usage.ru_stime, compile=float(run["compile_seconds"]))


def measure(preset: str) -> dict:
    """Cold then warm run of ``preset`` in a fresh cache folder."""
    with tempfile.TemporaryDirectory() as scratch:
        cache, out = Path(scratch) / "numba", Path(scratch) / "run"
        cold = run_once(preset, cache, out)
        kernels = len(list(cache.glob("*/kernels/tdlab_kernel_*.py")))  # under the folder keyed by the source
        warm = run_once(preset, cache, out)
    return dict(preset=preset, kernels=kernels, compile_cpu_s=round(cold["cpu"] - warm["cpu"], 2),
                cold_compile_s=round(cold["compile"], 2), cold_cpu_s=round(cold["cpu"], 2),
                cold_wall_s=round(cold["wall"], 2), warm_load_s=round(warm["compile"], 3),
                warm_cpu_s=round(warm["cpu"], 2), warm_wall_s=round(warm["wall"], 2),
                load=round(os.getloadavg()[0], 2))


def main(argv=None) -> None:
    args = parse_args(argv)
    import tdlab

    presets = args.presets or tdlab.presets()
    if isinstance(presets, dict):
        presets = list(presets)
    _, _, _, fingerprint, _, _ = start_session(False, None)
    print(f"machine: {cpu_model()}, {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}; tdlab source {fingerprint}")
    print(f"{'preset':32} {'kernels':>7} {'compile CPU':>11} {'cold compile':>12} {'cold CPU':>9} {'cold wall':>9} "
          f"{'warm load':>9} {'warm CPU':>8} {'warm wall':>9} {'load':>5}")
    rows = []
    for preset in presets:
        row = min((measure(preset) for _ in range(args.repeat)), key=lambda r: r["compile_cpu_s"])
        rows.append(row)
        print(f"{preset:32} {row['kernels']:7d} {row['compile_cpu_s']:10.1f}s {row['cold_compile_s']:11.1f}s "
              f"{row['cold_cpu_s']:8.1f}s {row['cold_wall_s']:8.1f}s {row['warm_load_s']:8.2f}s "
              f"{row['warm_cpu_s']:7.1f}s {row['warm_wall_s']:8.1f}s {row['load']:5.1f}", flush=True)
    print(json.dumps(rows))


if __name__ == "__main__":
    main()
