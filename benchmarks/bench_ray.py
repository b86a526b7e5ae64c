"""Benchmark: the Ray executor against the local engine on the same study, on this machine.

One run measures and prints

1. the local engine's time for the population (the reference), after a warm-up
   that pays for numba's compilation;
2. Ray's start-up: ``ray.init`` of a local instance, and the first task (a
   worker process starting, importing tdlab and loading the cached kernels);
3. the Ray executor's time for the same population with 1, 2, 4, … shards on
   warm workers, its throughput, its ratio to the local engine, and the
   overhead per shard (the slope of time against shards, the work being fixed);
4. the same with Ray given 1 CPU, to show how throughput grows with CPUs;
5. the whole ``tdlab.run(..., executor="ray")`` call when Ray is not running
   (it starts a local instance and shuts it down) against ``tdlab.run(...)``.

The machine is shared, so each run also reports the cores used by this
process and its Ray processes (from ``/proc``) and by everybody else, and the
agent-steps per CPU-second of this run: that figure hardly moves when other
processes take cores away, so it compares the executors on a busy machine
(their overhead shows as fewer agent-steps per CPU-second).

Only the population's run is timed in 1, 3 and 4 (``tdlab.executors.run_population``:
shards out, results back and merged), not the tables and files common to both.

The workload is Study 1's (linear Q-learning on CartPole, 400 random cos /
sigmoid / tanh units), 120 agents × 300 episodes by default, as in
``bench_linear_cartpole.py``, whose machine and contention helpers this script uses.

Usage (from the repository root)::

    .venv/bin/python benchmarks/bench_ray.py
    .venv/bin/python benchmarks/bench_ray.py --shards 1 2 4 8 --repeat 2 --episodes 150
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_linear_cartpole import core_count, cpu_model, machine_cpu_s, start_session, study_dict  # noqa: E402


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--episodes", type=int, default=300, help="training episodes per agent")
    p.add_argument("--seeds", type=int, default=10, help="seeds per configuration (12 configurations)")
    p.add_argument("--shards", type=int, nargs="+", default=[1, 2, 4, 8, 16, 32, 64], help="shard counts to run")
    p.add_argument("--repeat", type=int, default=3, help="runs per setting; the fastest is reported")
    p.add_argument("--skip-one-cpu", action="store_true", help="skip the runs with Ray given 1 CPU")
    p.add_argument("--use-cache", action="store_true", help="use tdlab's normal numba cache (default: a fresh one)")
    p.add_argument("--json", metavar="PATH", default=None, help="also write the figures as JSON to PATH")
    return p.parse_args(argv)


def tree_cpu() -> dict[int, float] | None:
    """CPU-seconds of this process and each of its descendants alive now (Ray's raylet, workers), from /proc."""
    try:
        stats = {}
        for proc in Path("/proc").iterdir():
            if proc.name.isdigit():
                try:
                    fields = (proc / "stat").read_text().rsplit(")", 1)[1].split()
                except OSError:
                    continue
                # After the command: state, ppid, …; utime and stime are fields 14 and 15 of the line.
                stats[int(proc.name)] = (int(fields[1]), int(fields[11]) + int(fields[12]))
    except OSError:
        return None
    children: dict[int, list[int]] = {}
    for pid, (ppid, _) in stats.items():
        children.setdefault(ppid, []).append(pid)
    tree, todo = {}, [os.getpid()]
    while todo:
        pid = todo.pop()
        tree[pid] = stats.get(pid, (0, 0))[1] / os.sysconf("SC_CLK_TCK")
        todo += children.get(pid, [])
    return tree


def tree_cpu_delta(before: dict[int, float] | None, after: dict[int, float] | None) -> float | None:
    """CPU-seconds the tree used between two looks (a process that exited in between is not counted)."""
    if before is None or after is None:
        return None
    return sum(max(0.0, cpu - before.get(pid, 0.0)) for pid, cpu in after.items())


class Busy:
    """Wall time, and the cores used by this run (this process and its Ray processes) and by others."""

    def __enter__(self):
        self.wall, self.cpu, self.mine = time.perf_counter(), machine_cpu_s(), tree_cpu()
        return self

    def __exit__(self, *exc):
        self.wall = time.perf_counter() - self.wall
        end, used = machine_cpu_s(), tree_cpu_delta(self.mine, tree_cpu())
        self.cores = None if used is None else used / self.wall
        busy = None if end is None or self.cpu is None else (end - self.cpu) / self.wall
        self.other_cores = None if busy is None or self.cores is None else max(0.0, busy - self.cores)
        return False


def timed_population(raw: dict, repeat: int, **options) -> dict:
    """The fastest of ``repeat`` runs of the population with executor ``options``."""
    from tdlab.api import prepare
    from tdlab.executors import ExecutorOptions, run_population

    best = None
    for _ in range(repeat):
        prepared = prepare(raw)  # agents change as they learn: a fresh population each time
        with Busy() as block:
            outcome = run_population(prepared, ExecutorOptions(**options))
        run = {"seconds": block.wall, "cores": block.cores, "other_cores": block.other_cores,
               "steps": outcome.log.steps, "provenance": outcome.provenance}
        if best is None or run["seconds"] < best["seconds"]:
            best = run
    best["steps_per_s"] = best["steps"] / best["seconds"]
    return best


def ray_init(num_cpus: int) -> float:
    import ray

    start = time.perf_counter()
    ray.init(num_cpus=num_cpus, include_dashboard=False, logging_level=logging.ERROR, log_to_driver=False)
    return time.perf_counter() - start


def ray_sweep(raw: dict, shard_counts: list[int], repeat: int, local_s: float) -> list[dict]:
    rows = []
    for shards in shard_counts:
        run = timed_population(raw, repeat, kind="ray", shards=shards)
        executor = run["provenance"]
        rows.append({"shards": len(executor["shards"]), "cpus_per_shard": executor["cpus_per_shard"],
                     "seconds": run["seconds"], "steps_per_s": run["steps_per_s"], "cores": run["cores"],
                     "other_cores": run["other_cores"], "steps": run["steps"],
                     "steps_per_cpu_s": run["steps"] / (run["cores"] * run["seconds"]) if run["cores"] else None,
                     "vs_local": run["seconds"] / local_s,
                     "task_seconds": [s["seconds"] for s in executor["shards"]]})
        print(f"  {rows[-1]['shards']:>4} shards x {rows[-1]['cpus_per_shard']} CPU: {run['seconds']:7.3f} s, "
              f"{run['steps_per_s']:>12,.0f} agent-steps/s, {run['seconds'] / local_s:5.2f}x the local time, "
              f"{cores_line(run)}", flush=True)
    return rows


def cores_line(run: dict) -> str:
    """Cores this run and others used, and agent-steps per CPU-second of this run (robust to contention)."""
    other = run.get("other_cores")
    flag = "  <- BUSY MACHINE" if other is not None and other > 0.2 else ""
    per_cpu = run["steps"] / (run["cores"] * run["seconds"]) if run.get("cores") else float("nan")
    return (f"{per_cpu:>9,.0f} per CPU-s; this run {run['cores']:.2f} cores, "
            f"others {'n/a' if other is None else f'{other:.2f}'}{flag}")


def per_shard_overhead(rows: list[dict]) -> float | None:
    """Seconds each extra shard adds: the slope of time over shards (same work, 1-CPU shards)."""
    points = [(r["shards"], r["seconds"]) for r in rows if r["cpus_per_shard"] == 1 and r["shards"] >= 2]
    if len(points) < 2:
        return None
    x, y = np.array(points, dtype=float).T
    return float(np.polyfit(x, y, 1)[0])


def main(argv=None) -> dict:
    args = parse_args(argv)
    started, load_before, t_import, fingerprint, cache_dir, threads = start_session(args.use_cache, None)
    import numba
    import ray

    import tdlab

    activations, alphas = ["cos", "sigmoid", "tanh"], [0.001, 0.002, 0.003, 0.0005]
    raw = study_dict(args.episodes, args.seeds, activations, alphas)
    total, usable = core_count()
    print(f"tdlab source {fingerprint}, Ray {ray.__version__}, numba {numba.__version__}, Python "
          f"{platform.python_version()}; CPU {cpu_model()}, {usable}/{total} cores; load {load_before[0]:.2f}")
    print(f"workload: Study 1, {len(activations) * len(alphas)} configurations x {args.seeds} seeds x "
          f"{args.episodes} episodes (+ the default test episodes)")

    with Busy() as warm:  # compiles into the (fresh) cache that Ray's workers will load from
        tdlab.run(dict(raw, episodes=2, seeds=1))
    print(f"warm-up (compile) {warm.wall:.2f} s")
    local = timed_population(raw, args.repeat, kind="local")
    print(f"local engine, {threads} threads: {local['seconds']:.3f} s, {local['steps_per_s']:,.0f} agent-steps/s "
          f"({local['steps']:,} agent-steps), {cores_line(local)}")

    startup: dict = {}
    startup["init_s"] = ray_init(usable)
    with Busy() as first:  # a 1-agent study: the time is the worker's start, not the work
        tdlab.run(dict(raw, episodes=1, seeds=1, grid={}), executor="ray", shards=1, plots=False)
    startup["first_task_s"] = first.wall
    print(f"Ray start-up: ray.init {startup['init_s']:.2f} s, first run of a 1-agent study {first.wall:.2f} s "
          "(worker start, import tdlab, load kernels)")
    with Busy() as tiny:
        tdlab.run(dict(raw, episodes=1, seeds=1, grid={}), executor="ray", shards=1, plots=False)
    startup["warm_tiny_run_s"] = tiny.wall
    # One worker per CPU exists from now on (each imported tdlab once), as in a long run.
    tdlab.run(dict(raw, episodes=1, seeds=usable), executor="ray", shards=usable * 2, plots=False)
    print(f"  the same 1-agent study on warm workers: {tiny.wall:.3f} s (fixed cost of a Ray run)")

    print(f"Ray executor, {usable} CPUs:")
    sweep = ray_sweep(raw, args.shards, args.repeat, local["seconds"])
    slope = per_shard_overhead(sweep)
    if slope is not None:
        print(f"  overhead per extra shard (slope, 1-CPU shards): {slope * 1000:.1f} ms")
    t0 = time.perf_counter()
    ray.shutdown()
    startup["shutdown_s"] = time.perf_counter() - t0

    one_cpu: list[dict] = []
    if not args.skip_one_cpu and usable > 1:
        ray_init(1)
        tdlab.run(dict(raw, episodes=1, seeds=1, grid={}), executor="ray", shards=1, plots=False)  # warm worker
        print("Ray executor, 1 CPU:")
        one_cpu = ray_sweep(raw, [s for s in args.shards if s <= 8], args.repeat, local["seconds"])
        ray.shutdown()

    with Busy() as whole_local:
        tdlab.run(raw, plots=False)
    with Busy() as whole_ray:
        tdlab.run(raw, executor="ray", plots=False)  # starts Ray here, default shards, shuts it down
    print(f"whole call, Ray not running: tdlab.run local {whole_local.wall:.2f} s, executor='ray' "
          f"{whole_ray.wall:.2f} s (+{whole_ray.wall - whole_local.wall:.2f} s: start, run, shut down Ray)")
    print(f"Ray shutdown {startup['shutdown_s']:.2f} s")
    load_after = os.getloadavg()
    others = [r["other_cores"] for r in [local, *sweep, *one_cpu] if r.get("other_cores") is not None]
    if others and max(others) > 0.2:
        print(f"WARNING: other processes used up to {max(others):.2f} cores during the measured runs (load average "
              f"{load_before[0]:.2f} -> {load_after[0]:.2f}); figures measured under contention are low")
    result = {"started": started, "fingerprint": fingerprint, "ray": ray.__version__, "cpu": cpu_model(),
              "cores": usable, "threads": threads, "local": {k: v for k, v in local.items() if k != "provenance"},
              "startup": startup, "sweep": sweep, "per_shard_overhead_s": slope, "one_cpu": one_cpu,
              "whole_local_s": whole_local.wall, "whole_ray_s": whole_ray.wall, "import_s": t_import,
              "cache_dir": cache_dir}
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
