"""Benchmark: each dense feature family of linear Q-learning on MountainCar-v0, engine against a plain numpy loop.

One run measures, for every family of the ``mountaincar-linear`` preset (the
notebook's 4 × 100 RBFSampler units on the standardised observation, Fourier
order 5 with α_i = α/‖c_i‖, a 10 × 10 grid of radial basis functions, and
polynomials of order 3 on the bounds-scaled observation):

1. the compiled engine's throughput (agent-steps per second) on a population
   of ``--seeds`` agents × ``--episodes`` episodes (cap 1,000, ε = 0, γ = 1),
   after a warm-up run that pays for compilation (reported separately);
2. a plain one-agent-at-a-time numpy loop on ``gymnasium.make("MountainCar-v0",
   max_episode_steps=1000)`` computing the same features with numpy array
   expressions (``cos(W s + b)``, ``cos(π C u)``, ``exp(−½ Σ ((s − c)/σ)²)``,
   ``Π s^c``), for ``--plain-seconds`` of wall-clock time;
3. the ratio, the machine and the CPU use of other processes (from /proc/stat).

Usage (from the repository root)::

    .venv/bin/python benchmarks/bench_feature_families.py
    .venv/bin/python benchmarks/bench_feature_families.py --seeds 10 --episodes 20 --plain-seconds 5
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_linear_cartpole import CpuMeter, core_count, cpu_line, cpu_model, start_session  # noqa: E402

MAX_STEPS = 1000
FAMILIES = {
    "random_units (RBFSampler, standardized)": (
        {"kind": "random_units", "scales": [5.0, 2.0, 1.0, 0.5], "units_per_scale": 100, "activation": "cos",
         "rbf_sampler_scale": True, "normalize": {"kind": "standardize", "samples": 10000}}, 0.01),
    "fourier order 5 (36 features)": ({"kind": "fourier", "order": 5, "step_sizes": "inverse_norm"}, 0.01),
    "rbf 10 x 10 (100 features)": ({"kind": "rbf", "centres": 10}, 0.05),
    "polynomial order 3 (16 features)": ({"kind": "polynomial", "order": 3}, 0.01),
}


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", type=int, default=20, help="agents per family (engine)")
    p.add_argument("--episodes", type=int, default=30, help="training episodes per agent (engine)")
    p.add_argument("--plain-seconds", type=float, default=8.0, help="wall-clock budget of each plain loop")
    p.add_argument("--threads", type=int, default=None, help="numba.set_num_threads(N) before running")
    p.add_argument("--use-cache", action="store_true", help="use tdlab's normal numba cache")
    return p.parse_args(argv)


def study(features: dict, alpha: float, seeds: int, episodes: int) -> dict:
    return {"name": "bench_feature_families", "env": {"id": "MountainCar-v0", "max_episode_steps": MAX_STEPS},
            "features": features, "learner": {"kind": "linear", "alpha": alpha, "gamma": 1.0},
            "exploration": {"epsilon": 0.0}, "episodes": episodes, "seeds": seeds}


def run_engine(raw: dict) -> dict:
    from tdlab.engine import build_agents, simulate
    from tdlab.experiment.study import expand

    _, configurations = expand(raw)
    agents, compiled = build_agents(configurations)
    assert all(compiled)
    with CpuMeter() as meter:
        log = simulate(agents, compiled)
    return dict(steps=int(log.steps), seconds=meter.wall, cpu=meter.summary(), agent=agents[0])


def plain_features(features: dict, agent):
    """A numpy closure obs → x(s) with the agent's own parameters (no tdlab code in the loop)."""
    import numpy as np

    d = agent.dense
    W, b, shift, scale, widths = d.W, d.b, d.norm_shift, d.norm_scale, d.widths
    clip = features.get("normalize", "bounds") == "bounds" or features["kind"] in ("fourier", "rbf", "polynomial")
    kind = features["kind"]

    def x_of(obs):
        s = (obs - shift) / scale
        if clip:
            s = np.clip(s, -1.0, 1.0)
        if kind == "random_units":
            return np.cos(W @ s + b) * d.unit_scale
        if kind == "fourier":
            return np.cos(np.pi * (W @ ((s + 1.0) * 0.5)))
        if kind == "rbf":
            return np.exp(-0.5 * (((s - W) / widths) ** 2).sum(axis=1))
        return np.prod(s ** W, axis=1)

    return x_of


def run_plain(features: dict, alpha: float, agent, seconds: float) -> dict:
    """Q-learning with ε = 0 (ties to the lowest action), one agent, gymnasium's MountainCar, numpy features."""
    import gymnasium as gym
    import numpy as np

    x_of = plain_features(features, agent)
    alpha_i = alpha * (agent.dense.alpha_scale if agent.dense.alpha_scale is not None else 1.0)
    env = gym.make("MountainCar-v0", max_episode_steps=MAX_STEPS)
    w = np.zeros((3, agent.dense.n_features))
    steps = episodes = 0
    with CpuMeter() as meter:
        deadline = time.perf_counter() + seconds
        while time.perf_counter() < deadline:
            obs, _ = env.reset(seed=episodes)
            x = x_of(obs.astype(np.float64))
            a = int(np.argmax(w @ x))
            while True:
                obs, r, terminated, truncated, _ = env.step(a)
                steps += 1
                x2 = x_of(obs.astype(np.float64))
                q2 = w @ x2
                delta = (r if terminated else r + q2.max()) - w[a] @ x
                w[a] += alpha_i * delta * x
                if terminated or truncated:
                    break
                x, a = x2, int(np.argmax(q2))
            episodes += 1
    env.close()
    return dict(steps=steps, seconds=meter.wall, cpu=meter.summary())


def main(argv=None) -> None:
    args = parse_args(argv)
    started, load, _, fingerprint, _, threads = start_session(args.use_cache, args.threads)
    import numba

    t0 = time.perf_counter()
    first = next(iter(FAMILIES.values()))
    run_engine(study(first[0], first[1], 1, 1))
    warmup = time.perf_counter() - t0
    total, usable = core_count()
    print("Feature families benchmark: linear Q-learning on MountainCar-v0 (cap 1,000, ε = 0, γ = 1)")
    print(f"  date (start)       {started}")
    print(f"  tdlab source       {fingerprint}")
    print(f"  CPU                {cpu_model()} ({total} CPUs online, {usable} usable)")
    print(f"  python / numba     {platform.python_version()} / {numba.__version__}, {threads} threads")
    print(f"  load average       {' '.join(f'{v:.2f}' for v in load)} (at start)")
    print(f"  warm-up (compile)  {warmup:.1f} s (excluded)")
    print(f"engine: {args.seeds} agents x {args.episodes} episodes per family; plain: one agent, "
          f"{args.plain_seconds:g} s per family")
    print(f"| family | engine agent-steps/s | plain numpy agent-steps/s | ratio |")
    print("|---|---|---|---|")
    notes = []
    for name, (features, alpha) in FAMILIES.items():
        engine = run_engine(study(features, alpha, args.seeds, args.episodes))
        plain = run_plain(features, alpha, engine["agent"], args.plain_seconds)
        e_rate, p_rate = engine["steps"] / engine["seconds"], plain["steps"] / plain["seconds"]
        print(f"| {name} | {e_rate:,.0f} | {p_rate:,.0f} | {e_rate / p_rate:,.0f}x |", flush=True)
        notes.append(f"  {name}: engine {cpu_line(engine['cpu'])}; plain {cpu_line(plain['cpu'])}")
        for c in (engine["cpu"], plain["cpu"]):
            if c["other_cores"] is not None and c["other_cores"] > 0.2:
                notes.append(f"  WARNING: other processes used {c['other_cores']:.2f} cores during {name}")
    print("\n".join(notes))


if __name__ == "__main__":
    main()
