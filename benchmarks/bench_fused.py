"""Benchmark: tdlab's engine against a hand-fused numba loop on the Study 2 workload (issue 23, item 7).

The workload is ``bench_tabular_cartpole.py``'s (Study 2: tabular Q-learning on
CartPole-v0, 200-step cap, 6x6x12x12 bins, the four cases eps0.2, glie,
greedy-q0, greedy-q50 x 10 seeds, 2,000 episodes each).  One run measures, in
turn (interleaved, ``--repeat`` rounds):

1. tdlab's engine (``expand`` -> ``build_agents`` -> ``simulate``, as the other
   benchmarks: the throughput includes handing each chunk's records to the log);
2. a hand-fused loop: one ``@njit(parallel=True)`` function, one agent per
   ``prange`` iteration, CartPole's step, the bins, xoshiro256**, epsilon-greedy
   and the Q-learning update written inline with every scalar in a local
   variable (the environment's state, the generator's four words, q(s, .)), and
   the per-episode records (return, discounted return, length, epsilon) written
   into (agents x episodes) arrays.

The fused loop does the engine's work draw for draw: it starts from the agents
tdlab built (their Q-tables and random streams), and the script checks that it
ends with the engine's Q-tables to the bit and the same agent-steps, so both
throughputs are for identical work.  What the fused loop leaves out: the
engine's chunking (50 returns to Python, each handing a window of records to
the ``EpisodeLog``), its generality (any environment, encoder, learner, rule,
schedules by kind, evaluation and test phases, divergence checks; the fused
loop knows two actions, constant or GLIE epsilon and a constant alpha).

It also reports how busy the engine keeps its threads: ``wall <= 1.1 x CPU /
threads`` (the engine's CPU over the simulation divided by the threads, against
the wall time), on the whole population and on each case alone.

Usage (from the repository root)::

    .venv/bin/python benchmarks/bench_fused.py --use-cache
    .venv/bin/python benchmarks/bench_fused.py --use-cache --repeat 7 --json /tmp/fused.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
from numba import njit, prange

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_linear_cartpole import (  # noqa: E402  (Study 1's helpers)
    CpuMeter,
    core_count,
    cpu_line,
    cpu_model,
    source_fingerprint,
    start_session,
)
from bench_tabular_cartpole import CASES, study_dict  # noqa: E402  (the Study 2 workload)

TARGET_RATIO = 0.8  # engine / fused
TARGET_STEPS_PER_S = 30_000_000
TARGET_BALANCE = 1.1  # wall <= 1.1 x CPU / threads

# CartPole's constants (Gymnasium's CartPoleEnv, as tdlab.envs.cartpole).
GRAVITY = 9.8
MASS_CART = 1.0
MASS_POLE = 0.1
TOTAL_MASS = MASS_POLE + MASS_CART
LENGTH = 0.5
POLE_MASS_LENGTH = MASS_POLE * LENGTH
FORCE_MAG = 10.0
TAU = 0.02
THETA_THRESHOLD = 12 * 2 * np.pi / 360
X_THRESHOLD = 2.4
GLIE = 1  # the fused loop's two epsilon schedules
CONSTANT = 0


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--episodes", type=int, default=2000, help="training episodes per agent")
    p.add_argument("--seeds", type=int, default=10, help="seeds per case; 4 cases")
    p.add_argument("--threads", type=int, default=None, help="numba.set_num_threads(N) before running")
    p.add_argument("--repeat", type=int, default=5, help="rounds of (engine, fused); the fastest of each is reported")
    p.add_argument("--skip-cases", action="store_true", help="do not run each case alone (the balance check)")
    p.add_argument("--use-cache", action="store_true",
                   help="use tdlab's normal numba cache, or $NUMBA_CACHE_DIR if set (default: a fresh temporary one)")
    p.add_argument("--json", metavar="PATH", default=None, help="also write the figures as JSON to PATH")
    return p.parse_args(argv)


# ------------------------------------------------------------------ the hand-fused loop
@njit(inline="always")
def _rotl(x, k):
    return (x << np.uint64(k)) | (x >> np.uint64(64 - k))


@njit(inline="always")
def _next(s0, s1, s2, s3):
    """xoshiro256**: a uniform on [0, 1) (53 bits) and the next state, all in registers."""
    result = _rotl(s1 * np.uint64(5), 7) * np.uint64(9)
    t = s1 << np.uint64(17)
    s2 ^= s0
    s3 ^= s1
    s1 ^= s2
    s0 ^= s3
    s2 ^= t
    s3 = _rotl(s3, 45)
    return float(result >> np.uint64(11)) * (1.0 / 9007199254740992.0), s0, s1, s2, s3


@njit(inline="always")
def _bin(index, o, lo, hi, n):
    """One dimension of the row-major bin index (equal bins, the edge bins take what lies outside)."""
    k = 0
    if o > lo:
        scaled = (o - lo) * n / (hi - lo)
        k = n - 1 if scaled >= n else int(scaled)
    return index * n + k


@njit(inline="always")
def _obs(v):
    return np.float64(np.float32(v))


@njit(parallel=True, nogil=True)
def fused_population(Q, rng, n_episodes, max_steps, eps_kind, eps_param, alpha, gamma, low, high, count,
                     ret, disc_ret, length, eps_out):
    """Q-learning on CartPole for every agent (one per prange iteration), everything inline.

    ``Q[i]`` is agent i's table (action-major, ``Q[i, a, s]``), ``rng[i]`` its
    xoshiro256** state (both updated in place); the records are (agents x episodes).
    """
    for i in prange(Q.shape[0]):
        s0, s1, s2, s3 = rng[i, 0], rng[i, 1], rng[i, 2], rng[i, 3]
        l0, l1, l2, l3 = low[0], low[1], low[2], low[3]
        h0, h1, h2, h3 = high[0], high[1], high[2], high[3]
        n0, n1, n2, n3 = count[0], count[1], count[2], count[3]
        for e in range(n_episodes):
            epsilon = eps_param[i] / (eps_param[i] + e) if eps_kind[i] == GLIE else eps_param[i]
            # reset: every state variable uniform in (-0.05, 0.05)
            u, s0, s1, s2, s3 = _next(s0, s1, s2, s3)
            x = -0.05 + 2.0 * 0.05 * u
            u, s0, s1, s2, s3 = _next(s0, s1, s2, s3)
            x_dot = -0.05 + 2.0 * 0.05 * u
            u, s0, s1, s2, s3 = _next(s0, s1, s2, s3)
            theta = -0.05 + 2.0 * 0.05 * u
            u, s0, s1, s2, s3 = _next(s0, s1, s2, s3)
            theta_dot = -0.05 + 2.0 * 0.05 * u
            phi = _bin(_bin(_bin(_bin(0, _obs(x), l0, h0, n0), _obs(x_dot), l1, h1, n1),
                            _obs(theta), l2, h2, n2), _obs(theta_dot), l3, h3, n3)
            G = 0.0
            G_discounted = 0.0
            discount = 1.0
            steps = 0
            while True:
                # epsilon-greedy on q(S, .), ties at random
                q0, q1 = Q[i, 0, phi], Q[i, 1, phi]
                explore = False
                if epsilon > 0.0:
                    u, s0, s1, s2, s3 = _next(s0, s1, s2, s3)
                    explore = u < epsilon
                if explore or q1 == q0:
                    u, s0, s1, s2, s3 = _next(s0, s1, s2, s3)
                    a = int(u * 2)
                    a = a if a < 2 else 1
                else:
                    a = 1 if q1 > q0 else 0
                # CartPole's Euler step (Gymnasium's order of operations)
                force = FORCE_MAG if a == 1 else -FORCE_MAG
                costheta = np.cos(theta)
                sintheta = np.sin(theta)
                temp = (force + POLE_MASS_LENGTH * (theta_dot * theta_dot) * sintheta) / TOTAL_MASS
                thetaacc = (GRAVITY * sintheta - costheta * temp) / (
                    LENGTH * (4.0 / 3.0 - MASS_POLE * (costheta * costheta) / TOTAL_MASS))
                xacc = temp - POLE_MASS_LENGTH * thetaacc * costheta / TOTAL_MASS
                x = x + TAU * x_dot
                x_dot = x_dot + TAU * xacc
                theta = theta + TAU * theta_dot
                theta_dot = theta_dot + TAU * thetaacc
                terminated = x < -X_THRESHOLD or x > X_THRESHOLD or theta < -THETA_THRESHOLD or theta > THETA_THRESHOLD
                reward = 1.0
                steps += 1
                G += reward
                G_discounted += discount * reward
                discount *= gamma
                truncated = (not terminated) and steps >= max_steps
                phi_next = _bin(_bin(_bin(_bin(0, _obs(x), l0, h0, n0), _obs(x_dot), l1, h1, n1),
                                     _obs(theta), l2, h2, n2), _obs(theta_dot), l3, h3, n3)
                # Q-learning: delta = R + gamma max_a Q(S', a) - Q(S, A), no bootstrap on termination
                p0, p1 = Q[i, 0, phi_next], Q[i, 1, phi_next]
                best = p1 if (p1 > p0 or p1 != p1) else p0
                q_sa = q1 if a == 1 else q0
                delta = reward - q_sa if terminated else reward + gamma * best - q_sa
                Q[i, a, phi] += alpha * delta
                if terminated or truncated:
                    break
                phi = phi_next
            ret[i, e] = G
            disc_ret[i, e] = G_discounted
            length[i, e] = steps
            eps_out[i, e] = epsilon
        rng[i, 0], rng[i, 1], rng[i, 2], rng[i, 3] = s0, s1, s2, s3


def fused_inputs(raw: dict) -> dict:
    """The fused loop's arrays for the study ``raw``: tdlab's agents' starting tables and streams (copied)."""
    from tdlab.engine import build_agents
    from tdlab.experiment.study import expand
    from tdlab.exploration import schedules

    _, configurations = expand(raw)
    agents, _ = build_agents(configurations)
    studies = [a.study for a in agents]
    assert all(a.n_episodes == s.episodes for a, s in zip(agents, studies)), "the fused loop has no test phase"
    kinds, params = [], []
    for s in studies:
        kind, p = schedules.encode(s.exploration.epsilon, s.episodes)
        assert kind in (schedules.CONSTANT, schedules.GLIE)
        kinds.append(GLIE if kind == schedules.GLIE else CONSTANT)
        params.append(p[0])
        assert schedules.encode(s.learner.alpha, s.episodes)[0] == schedules.CONSTANT
    first = studies[0]
    features = first.features
    return dict(Q=np.stack([a.w for a in agents]), rng=np.stack([a.rng for a in agents]),
                n_episodes=first.episodes, max_steps=first.env.max_episode_steps or 200,
                eps_kind=np.array(kinds, dtype=np.int64), eps_param=np.array(params),
                alpha=float(first.learner.alpha), gamma=float(first.learner.gamma),
                low=np.array(features.low, dtype=np.float64), high=np.array(features.high, dtype=np.float64),
                count=np.array(features.bins, dtype=np.int64))


def run_fused(inputs: dict) -> dict:
    """One run of the fused loop from the agents' starting state; returns its figures and its final tables."""
    Q, rng = inputs["Q"].copy(), inputs["rng"].copy()
    n, e = Q.shape[0], inputs["n_episodes"]
    ret, disc_ret, eps_out = np.full((n, e), np.nan), np.full((n, e), np.nan), np.full((n, e), np.nan)
    length = np.zeros((n, e), dtype=np.int64)
    with CpuMeter() as meter:
        fused_population(Q, rng, e, inputs["max_steps"], inputs["eps_kind"], inputs["eps_param"], inputs["alpha"],
                         inputs["gamma"], inputs["low"], inputs["high"], inputs["count"], ret, disc_ret, length,
                         eps_out)
    return dict(steps=int(length.sum()), simulate_s=meter.wall, cpu=meter.summary(), Q=Q,
                agent_steps=length.sum(axis=1), ret=ret)


def run_engine(raw: dict) -> dict:
    """One run of tdlab's engine (``build_agents`` -> ``simulate``); returns its figures and its final tables."""
    from tdlab.engine import build_agents, simulate
    from tdlab.experiment.study import expand

    _, configurations = expand(raw)
    agents, compiled = build_agents(configurations)
    with CpuMeter() as meter:
        log = simulate(agents, compiled)
    return dict(steps=int(log.steps), simulate_s=meter.wall, cpu=meter.summary(), all_compiled=all(compiled),
                Q=np.stack([a.w for a in agents]), agent_steps=np.asarray(log.agent_steps))


def rate(run: dict) -> float:
    return run["steps"] / run["simulate_s"]


def balance(run: dict, threads: int) -> float:
    """Wall time over CPU / threads (1.0: every thread busy the whole run)."""
    return run["simulate_s"] / max(run["cpu"]["own_cpu_s"] / threads, 1e-12)


# ---------------------------------------------------------------------- main
def main(argv=None) -> dict:
    args = parse_args(argv)
    started, load_before, t_import, fingerprint, cache_dir, threads = start_session(args.use_cache, args.threads)
    import numba

    raw = study_dict(args.episodes, args.seeds)
    t0 = time.perf_counter()
    run_engine(study_dict(2, 1))  # compiles (or loads) the engine's kernel
    engine_warmup = time.perf_counter() - t0
    inputs = fused_inputs(raw)
    t0 = time.perf_counter()
    small = fused_inputs(study_dict(2, 1))
    run_fused(small)  # compiles the fused loop
    fused_warmup = time.perf_counter() - t0

    engines, fuseds = [], []
    for k in range(max(1, args.repeat)):
        engines.append(run_engine(raw))
        fuseds.append(run_fused(inputs))
        print(f"  round {k + 1}/{args.repeat}: engine {rate(engines[-1]):>12,.0f} agent-steps/s "
              f"({cpu_line(engines[-1]['cpu'])}); fused {rate(fuseds[-1]):>12,.0f} ({cpu_line(fuseds[-1]['cpu'])})",
              flush=True)
    same_tables = all(np.array_equal(e["Q"], f["Q"]) for e, f in zip(engines, fuseds))
    same_steps = all(np.array_equal(e["agent_steps"], f["agent_steps"]) for e, f in zip(engines, fuseds))
    eng, fus = max(engines, key=rate), max(fuseds, key=rate)

    cases = []
    if not args.skip_cases:
        for case in CASES:
            run = run_engine(study_dict(args.episodes, args.seeds, cases=[case]))
            cases.append(dict(case=case[0], steps=run["steps"], simulate_s=run["simulate_s"], cpu=run["cpu"],
                              steps_per_s=rate(run), balance=balance(run, threads)))

    total_cpus, usable_cpus = core_count()
    result = dict(
        date=started, tdlab_source=fingerprint, tdlab_source_changed_during_run=source_fingerprint() != fingerprint,
        command=" ".join([os.path.relpath(sys.executable)] + sys.argv), cpu_model=cpu_model(),
        cpus_online=total_cpus, cpus_usable=usable_cpus, python=platform.python_version(), numba=numba.__version__,
        numba_threads=threads, numba_cache_dir=cache_dir, loadavg_at_start=load_before,
        loadavg_at_end=os.getloadavg(), import_s=t_import, engine_warmup_s=engine_warmup,
        fused_warmup_s=fused_warmup, agents=int(inputs["Q"].shape[0]), episodes=args.episodes,
        steps=eng["steps"], same_tables=same_tables, same_agent_steps=same_steps,
        engine=dict(repeats=[rate(r) for r in engines], steps_per_s=rate(eng), cpu=eng["cpu"],
                    cpu_ns_per_step=1e9 * eng["cpu"]["own_cpu_s"] / eng["steps"], balance=balance(eng, threads)),
        fused=dict(repeats=[rate(r) for r in fuseds], steps_per_s=rate(fus), cpu=fus["cpu"],
                   cpu_ns_per_step=1e9 * fus["cpu"]["own_cpu_s"] / fus["steps"]),
        ratio=rate(eng) / rate(fus),
        ratio_median=float(np.median([rate(e) / rate(f) for e, f in zip(engines, fuseds)])),
        cases=cases,
    )
    report(result)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)
    return result


def report(r: dict) -> None:
    e, f = r["engine"], r["fused"]
    print(f"Study 2 workload, tdlab's engine against a hand-fused numba loop ({r['agents']} agents x "
          f"{r['episodes']} episodes, {r['steps']:,} agent-steps)")
    print(f"  date (start)       {r['date']}")
    print(f"  tdlab source       {r['tdlab_source']}")
    print(f"  CPU                {r['cpu_model']}  ({r['cpus_online']} CPUs online, {r['cpus_usable']} usable)")
    print(f"  python / numba     {r['python']} / {r['numba']}, {r['numba_threads']} threads")
    print(f"  load average       {' '.join(f'{v:.2f}' for v in r['loadavg_at_start'])} at start, "
          f"{' '.join(f'{v:.2f}' for v in r['loadavg_at_end'])} at end")
    print(f"  warm-up            engine {r['engine_warmup_s']:.2f} s, fused {r['fused_warmup_s']:.2f} s (excluded)")
    print(f"  same work          final Q-tables equal to the bit: {r['same_tables']}; "
          f"agent-steps per agent equal: {r['same_agent_steps']}")
    for name, x in (("engine", e), ("fused", f)):
        print(f"  {name:7s} best     {x['steps_per_s']:>12,.0f} agent-steps/s, {x['cpu_ns_per_step']:.1f} ns CPU per "
              f"step ({cpu_line(x['cpu'])}); all: {', '.join(f'{v / 1e6:.1f} M' for v in x['repeats'])}")
    print(f"  ratio engine/fused {r['ratio']:.2f} (best against best; median of the rounds {r['ratio_median']:.2f}; "
          f"target >= {TARGET_RATIO}: {'met' if r['ratio'] >= TARGET_RATIO else 'NOT met'})")
    print(f"  engine >= 30 M/s   {'met' if e['steps_per_s'] >= TARGET_STEPS_PER_S else 'NOT met'}")
    print(f"  balance            whole population: wall = {e['balance']:.3f} x CPU/threads "
          f"(target <= {TARGET_BALANCE})")
    for c in r["cases"]:
        print(f"    only {c['case']:11s} {c['steps']:>10,} agent-steps, {c['steps_per_s']:>12,.0f} agent-steps/s, "
              f"wall = {c['balance']:.3f} x CPU/threads ({cpu_line(c['cpu'])})")
    if not (r["same_tables"] and r["same_agent_steps"]):
        print("WARNING: the fused loop did not do the engine's work (tables or steps differ)")
    busy = [x["cpu"].get("other_cores") for x in (e, f)] + [c["cpu"].get("other_cores") for c in r["cases"]]
    if any(b is not None and b > 0.2 for b in busy):
        print("WARNING: other processes used more than 0.2 cores during a reported figure; rerun on an idle machine")


if __name__ == "__main__":
    main()
