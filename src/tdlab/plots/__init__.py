"""Figures drawn from a run's tables, so ``tdlab plot DIR`` can redraw them without training."""

from __future__ import annotations

from pathlib import Path

from tdlab.plots.learning_curves import plot_final_returns, plot_learning_curves
from tdlab.plots.value_heatmaps import plot_value_heatmaps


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
    if results.snapshots:
        _, configurations = expand(results.config)
        files += plot_value_heatmaps(results, configurations, folder, hints.get("value_heatmap", {}))
    return files


def plot_run(directory: str | Path) -> list[Path]:
    """Redraw the figures of a run folder from its files alone."""
    from tdlab.results import rundir
    from tdlab.results.results import Results

    results = Results.load(directory)
    return plot_results(results, Path(directory) / rundir.PLOTS_DIR)
