"""Figures drawn from a run's tables, so ``tdlab plot DIR`` can redraw them without training."""

from __future__ import annotations

from pathlib import Path

from tdlab.plots.learning_curves import plot_final_returns, plot_learning_curves
from tdlab.plots.mountain_car_linear import plot_mountain_car_linear
from tdlab.plots.q_maps import plot_q_maps
from tdlab.plots.success import plot_cumulative_successes, plot_test_success
from tdlab.plots.value_heatmaps import plot_value_heatmaps
from tdlab.plots.windowed import DEFAULT_WINDOW, plot_max_position, plot_windowed_returns


def plot_results(results, folder: str | Path) -> list[Path]:
    """Draw every figure of ``results`` into ``folder``; return the files written."""
    from tdlab.experiment.study import expand

    folder = Path(folder)
    hints = results.config.get("plots") or {}
    title = str(results.config.get("name", ""))
    files = [
        plot_learning_curves(results.episodes, results.agents, folder / "learning_curves.png",
                             hints.get("learning_curves", {}), title, list(results.config.get("grid") or {})),
        plot_final_returns(results.summary, folder / "final_returns.png", title),
    ]
    files.append(plot_windowed_returns(results.episodes, results.agents, folder / "windowed_returns.png",
                                       int(hints.get("window", DEFAULT_WINDOW)), title))
    _, configurations = expand(results.config)
    if "max_position" in results.episodes.columns:
        goals = {c.index: goal_position(c.study) for c in configurations}
        files.append(plot_max_position(results.episodes, results.agents,
                                       {k: v for k, v in goals.items() if v is not None},
                                       folder / "max_position.png", title))
    if "success" in results.episodes.columns:
        files.append(plot_cumulative_successes(results.episodes, results.agents,
                                               folder / "cumulative_successes.png", title))
        if "test_success_rate_mean" in results.summary.columns:
            files.append(plot_test_success(results.summary, folder / "test_success_rate.png", title))
    files += plot_mountain_car_linear(results, configurations, folder, title)
    if results.snapshots:
        files += plot_value_heatmaps(results, configurations, folder, hints.get("value_heatmap", {}))
        files += plot_q_maps(results, configurations, folder)
    return files


def goal_position(study) -> float | None:
    """The goal position of a mountain-car configuration (None for other environments)."""
    from tdlab.envs import mountain_car
    from tdlab.envs.compiled import COMPILED_ENVS, MOUNTAIN_CAR

    spec = COMPILED_ENVS.get(study.env.id)
    if spec is None or spec.kind != MOUNTAIN_CAR:
        return None
    return float(spec.params(study.env.id, study.env_kwargs())[mountain_car.P_GOAL_POSITION])


def plot_run(directory: str | Path) -> list[Path]:
    """Redraw the figures of a run folder from its files alone."""
    from tdlab.results import rundir
    from tdlab.results.results import Results

    results = Results.load(directory)
    return plot_results(results, Path(directory) / rundir.PLOTS_DIR)
