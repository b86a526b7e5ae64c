"""Benchmark: `tdlab tune` (batches of trials as one population) against Optuna driving one tdlab run per trial.

Both tune α and a constant ε of Study 2 (tabular Q-learning on CartPole-v0,
6 × 6 × 8 × 8 bins, γ = 0.99; ``--seeds`` seeds and ``--episodes`` episodes
per trial, no test phase), scored by the final-window mean return, with TPE
seeded alike, ``--trials`` trials each, in the same script run:

1. **tdlab tune**: ``tdlab.tune(study, trials=N, batch=B)``: Optuna asks B
   trials at a time (TPE with the constant liar), tdlab runs them as one
   population of B × seeds agents;
2. **one run per trial**: ``optuna.create_study(...).optimize(objective)``,
   the objective calling ``tdlab.run`` on the study with the trial's α and ε
   (the usual way: rlberry, RL Baselines Zoo).

Both use the same compiled kernel, compiled (or loaded) once before the timing;
both runs' agents use the same seeds, so the objectives are comparable, and
both keep their trials in SQLite (tdlab tune's default storage).
Figures: wall seconds of each, the ratio, and the best objective each found
(with its α and ε).  The machine is shared: the CPU other processes used over
each part is printed beside it.

Usage (from the repository root)::

    .venv/bin/python benchmarks/bench_tune.py
    .venv/bin/python benchmarks/bench_tune.py --trials 64 --batch 16 --episodes 500
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_linear_cartpole import CpuMeter, cpu_line, cpu_model, core_count  # noqa: E402


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--trials", type=int, default=256)
    p.add_argument("--batch", type=int, default=32)
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--seed", type=int, default=0, help="TPE's seed (both)")
    return p.parse_args(argv)


def study(episodes: int, seeds: int) -> dict:
    from tdlab.experiment.study import read_study

    base = read_study("cartpole-exploration")
    for key in ("cases", "snapshots", "plots", "description"):
        base.pop(key, None)
    base.update(name="study2-tune", episodes=episodes, seeds=seeds, test_episodes=0)
    return base


SEARCH = {"learner.alpha": {"low": 0.01, "high": 1.0, "log": True},
          "exploration.epsilon": {"low": 0.0, "high": 0.5}}


def one_run_per_trial(base: dict, trials: int, seed: int, storage: str):
    """Optuna's own loop: one ``tdlab.run`` per trial (its trials in the same kind of storage as tdlab tune's)."""
    import optuna

    import tdlab

    def objective(trial) -> float:
        alpha = trial.suggest_float("learner.alpha", 0.01, 1.0, log=True)
        epsilon = trial.suggest_float("exploration.epsilon", 0.0, 0.5)
        results = tdlab.run(base, set={"learner.alpha": alpha, "exploration.epsilon": epsilon}, plots=False)
        return float(results.summary["final_return_mean"].iloc[0])

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    optuna_study = optuna.create_study(direction="maximize", sampler=optuna.samplers.TPESampler(seed=seed),
                                       storage=storage)
    optuna_study.optimize(objective, n_trials=trials)
    return optuna_study.best_value, optuna_study.best_params


def main(argv=None) -> None:
    args = parse_args(argv)
    import tdlab

    base = study(args.episodes, args.seeds)
    print(f"machine: {cpu_model()}, {core_count()} CPUs; {args.trials} trials, batch {args.batch}, "
          f"{args.seeds} seeds × {args.episodes} episodes per trial")
    tdlab.run(base, seeds=1, episodes=2, plots=False)  # the kernel compiled (or loaded) before any timing
    with tempfile.TemporaryDirectory() as folder, CpuMeter() as batched:
        tuned = tdlab.tune({**base, "search": SEARCH}, trials=args.trials, batch=args.batch, out=f"{folder}/tuned",
                           seed=args.seed, plots=False)
    print(f"tdlab tune (batch {args.batch}):   {batched.wall:8.1f} s wall, best {tuned.best_value:.2f} with "
          f"{tuned.best_params}; {cpu_line(batched.summary())}", flush=True)
    with tempfile.TemporaryDirectory() as folder, CpuMeter() as single:
        best_value, best_params = one_run_per_trial(base, args.trials, args.seed, f"sqlite:///{folder}/optuna.db")
    print(f"one tdlab run per trial:  {single.wall:8.1f} s wall, best {best_value:.2f} with {best_params}; "
          f"{cpu_line(single.summary())}")
    print(f"ratio (one run per trial / tdlab tune): {single.wall / batched.wall:.2f}×")


if __name__ == "__main__":
    main()
