"""The figures of a linear learner on a mountain car: steps per episode (log axis) and the cost-to-go surfaces.

``cost_to_go.png`` is every configuration after training (mean over seeds);
a configuration with ``snapshots`` also gets ``cost_to_go_runs_NN_<label>.png``,
one run's surface at each snapshot moment (S&B Figure 10.1's panels).
"""

from __future__ import annotations

import re
from pathlib import Path

from tdlab.plots.cost_to_go import plot_cost_to_go, plot_cost_to_go_snapshots
from tdlab.plots.rows import figure_rows
from tdlab.plots.steps_per_episode import plot_steps_per_episode


def snapshot_figure_name(configuration) -> str:
    """``cost_to_go_runs_<index, 2 digits>_<label made a file name>.png``."""
    slug = re.sub(r"[^A-Za-z0-9]+", "-", configuration.label).strip("-")[:60] or "configuration"
    return f"cost_to_go_runs_{configuration.index:02d}_{slug}.png"


def plot_mountain_car_linear(results, configurations, folder: Path, title: str = "", hints: dict | None = None,
                             skipped: dict | None = None) -> list[Path]:
    """The figures if every configuration is a linear learner on a mountain car; otherwise none."""
    from tdlab.envs.compiled import COMPILED_ENVS, MOUNTAIN_CAR
    from tdlab.envs.labels import observation_labels
    from tdlab.plots.style import NoData

    hints = hints or {}
    studies = [c.study for c in configurations]
    spec = [COMPILED_ENVS.get(s.env.id) for s in studies]
    if not studies or any(s.learner.kind != "linear" for s in studies) or \
            any(e is None or e.kind != MOUNTAIN_CAR for e in spec):
        return []
    first = studies[0]
    cap = first.env.max_episode_steps or spec[0].default_max_episode_steps
    shown = (hints.get("steps_per_episode") or {}).get("episodes")
    files = [plot_steps_per_episode(figure_rows(results, "steps_per_episode"), results.agents, folder / "steps_per_episode.png", title,
                                    cap if all((s.env.max_episode_steps or cap) == cap for s in studies) else None,
                                    shown)]
    from tdlab.engine.agents import observation_bounds  # the engine (numba): only for these figures

    low, high, _ = observation_bounds(first)
    labels = observation_labels(first.env.id, 2)
    files.append(plot_cost_to_go(results, configurations, folder / "cost_to_go.png", low, high, labels, title))
    for configuration in configurations:
        if not configuration.study.snapshots:
            continue
        name = snapshot_figure_name(configuration)
        try:
            files.append(plot_cost_to_go_snapshots(results, configuration, folder / name, low, high, labels, title))
        except NoData as reason:
            if skipped is not None:
                skipped[name] = str(reason)
    return files
