"""Small real run folders for the report's tests, made once per test session and shared by its test files."""

from __future__ import annotations

from pathlib import Path

import tdlab
from tdlab.plots import plot_results

#: name -> (study, overrides): every kind of figure tdlab draws appears in one of them.
RUNS = {
    # value heatmaps (binned tabular with snapshots), cases
    "cartpole": ("cartpole-exploration", {"seeds": 2, "episodes": 20, "test_episodes": 3}),
    # the same study with another α, to compare with
    "cartpole-fast": ("cartpole-exploration", {"seeds": 2, "episodes": 20, "test_episodes": 3,
                                               "set": {"learner.alpha": 0.3}}),
    # max position, Q-value maps (2-D binned with snapshots), a grid
    "mountaincar": ("mountaincar", {"seeds": 2, "episodes": 12, "test_episodes": 2,
                                    "set": {"env.max_episode_steps": 200}}),
    # steps per episode and cost-to-go (linear learners on a mountain car)
    "mountaincar-linear": ("mountaincar-linear", {"seeds": 2, "episodes": 3, "test_episodes": 1,
                                                  "set": {"env.max_episode_steps": 100}}),
    # the sweep figure (plots.sweep)
    "cliff": ("sb-cliff-walking", {"seeds": 2, "episodes": 12,
                                   "set": {"grid.learner.alpha": [0.5, 1.0], "plots.sweep.last": 5}}),
    # % left actions from A
    "maximization-bias": ("sb-maximization-bias", {"seeds": 3, "episodes": 10}),
    # one run's cost-to-go at its snapshot moments (linear, mountain car, snapshots)
    "mountain-car-tiles": ("sb-mountain-car-tiles-cost-to-go", {"episodes": 3,
                                                                "set": {"snapshots": [1, "end"],
                                                                        "env.max_episode_steps": 300}}),
    # success figures
    "robot": ("robot-collision-avoidance", {"seeds": 2, "episodes": 20, "test_episodes": 3,
                                            "set": {"env.max_episode_steps": 100}}),
}

_made: dict[tuple[Path, str], Path] = {}


def run_folder(base: Path, name: str) -> Path:
    """The run folder ``name`` of :data:`RUNS` under ``base`` (run and saved on first use)."""
    key = (base, name)
    if key not in _made:
        study, overrides = RUNS[name]
        folder = base / "report-runs" / name
        if not folder.is_dir():
            tdlab.run(study, **overrides).save(folder, plots=plot_results)
        _made[key] = folder
    return _made[key]


def hostile_study(name: str, label: str, description: str) -> dict:
    """A small Chain-v0 study whose name, description and a case label are the given (hostile) texts."""
    return {
        "name": name,
        "description": description,
        "env": {"id": "tdlab/Chain-v0", "n_states": 5, "max_episode_steps": 30},
        "features": {"kind": "discrete"},
        "learner": {"kind": "tabular", "rule": "q_learning", "alpha": 0.5, "gamma": 0.9},
        "exploration": {"epsilon": 0.2},
        "episodes": 10,
        "seeds": 2,
        "seed": 0,
        "test_episodes": 2,
        "cases": [{"label": label, "learner.alpha": 0.5}, {"label": "plain", "learner.alpha": 0.1}],
    }
