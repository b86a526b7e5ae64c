"""Figures drawn from a run's tables, so ``tdlab plot DIR`` can redraw them without training.

A run that degenerates (every agent diverged, no test episodes, no arrival)
still gets every figure that has data.  A figure with nothing to draw raises
:class:`~tdlab.plots.style.NoData` with the reason; :func:`plot_results`
records it, writes the reasons to ``plots/skipped.txt`` and goes on with the
next figure, so a run folder is always complete.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from tdlab.plots.learning_curves import plot_final_returns, plot_learning_curves
from tdlab.plots.left_from_a import plot_left_from_a
from tdlab.plots.mountain_car_linear import plot_mountain_car_linear
from tdlab.plots.q_maps import plot_q_maps
from tdlab.plots.rows import figure_rows
from tdlab.plots.style import NoData
from tdlab.plots.success import plot_cumulative_successes, plot_test_success
from tdlab.plots.sweep import plot_sweep
from tdlab.plots.titles import run_title
from tdlab.plots.value_heatmaps import plot_value_heatmaps
from tdlab.plots.windowed import DEFAULT_WINDOW, plot_max_position, plot_windowed_returns

#: The note of the figures a run folder does not have, and why.
SKIPPED_FILE = "skipped.txt"


class Figures(list):
    """The figure files written (a list of paths) and ``skipped``: figure name → why it was not drawn."""

    def __init__(self):
        super().__init__()
        self.skipped: dict[str, str] = {}

    def draw(self, name: str, make: Callable[[], object]) -> None:
        """Draw one figure (or several: ``make`` may return a list of paths); a :class:`NoData` is noted."""
        try:
            made = make()
        except NoData as reason:
            self.skipped[name] = str(reason)
            return
        self.extend(made if isinstance(made, list) else [made])

    def write_note(self, folder: Path) -> None:
        """``skipped.txt``: one line per skipped figure; no file when none was skipped."""
        note = folder / SKIPPED_FILE
        if self.skipped:
            folder.mkdir(parents=True, exist_ok=True)
            note.write_text("".join(f"{name}: {why}\n" for name, why in self.skipped.items()))
        elif note.exists():
            note.unlink()


def plot_results(results, folder: str | Path) -> Figures:
    """Draw every figure of ``results`` that has data into ``folder``; return the files (and what was skipped).

    Each figure reads only the columns and phases it draws (:data:`tdlab.plots.rows.FIGURE_COLUMNS`):
    from a run folder, only those are read from ``episodes.parquet``.
    """
    from tdlab.experiment.study import expand

    folder = Path(folder)
    hints = results.config.get("plots") or {}
    title = run_title(results.config, results.run)  # the study's name, and what a modified run changed
    agents, summary = results.agents, results.summary
    columns = results.episode_columns()
    figures = Figures()
    figures.draw("learning_curves.png", lambda: plot_learning_curves(
        figure_rows(results, "learning_curves"), agents, folder / "learning_curves.png",
        hints.get("learning_curves", {}), title, list(results.config.get("grid") or {})))
    figures.draw("final_returns.png", lambda: plot_final_returns(summary, folder / "final_returns.png", title))
    figures.draw("windowed_returns.png", lambda: plot_windowed_returns(
        figure_rows(results, "windowed_returns"), agents, folder / "windowed_returns.png",
        int(hints.get("window", DEFAULT_WINDOW)), title))
    _, configurations = expand(results.config)
    if "max_position" in columns:
        goals = {c.index: goal_position(c.study) for c in configurations}
        figures.draw("max_position.png", lambda: plot_max_position(
            figure_rows(results, "max_position"), agents, {k: v for k, v in goals.items() if v is not None},
            folder / "max_position.png", title))
    if "success" in columns:
        if any(c.study.record.every > 1 for c in configurations):
            figures.skipped["cumulative_successes.png"] = ("the study records every k-th training episode "
                                                           "(record.every), so arrivals cannot be counted from its rows")
        else:
            figures.draw("cumulative_successes.png", lambda: plot_cumulative_successes(
                figure_rows(results, "cumulative_successes"), agents, folder / "cumulative_successes.png", title))
        if "test_success_rate_mean" in summary.columns:
            figures.draw("test_success_rate.png", lambda: plot_test_success(
                summary, folder / "test_success_rate.png", title))
        elif any(c.study.test_episodes == 0 for c in configurations):
            figures.skipped["test_success_rate.png"] = "the study has no test episodes (test_episodes: 0)"
        else:
            figures.skipped["test_success_rate.png"] = "no agent reached the test phase (every seed diverged)"
    if hints.get("sweep"):
        figures.draw("sweep.png", lambda: plot_sweep(figure_rows(results, "sweep"), agents, folder / "sweep.png",
                                                     hints["sweep"], title))
    if "left_from_a" in columns:
        figures.draw("left_from_a.png", lambda: plot_left_from_a(figure_rows(results, "left_from_a"), agents,
                                                                 configurations, folder / "left_from_a.png", title))
    figures.draw("steps_per_episode.png", lambda: plot_mountain_car_linear(results, configurations, folder, title,
                                                                           hints, figures.skipped))
    if results.snapshots:
        figures.extend(plot_value_heatmaps(results, configurations, folder, hints.get("value_heatmap", {}),
                                           figures.skipped))
        figures.extend(plot_q_maps(results, configurations, folder, figures.skipped))
    figures.write_note(folder)
    return figures


def goal_position(study) -> float | None:
    """The goal position of a mountain-car configuration (None for other environments)."""
    from tdlab.envs import mountain_car
    from tdlab.envs.compiled import COMPILED_ENVS, MOUNTAIN_CAR

    spec = COMPILED_ENVS.get(study.env.id)
    if spec is None or spec.kind != MOUNTAIN_CAR:
        return None
    return float(spec.params(study.env.id, study.env_kwargs())[mountain_car.P_GOAL_POSITION])


def plot_run(directory: str | Path) -> Figures:
    """Redraw the figures of a run folder from its files alone (replacing only tdlab's figure files in ``plots/``)."""
    from tdlab.results import rundir
    from tdlab.results.results import Results

    from tdlab.results.lock import folder_lock

    results = Results.load(directory, episodes="lazy")  # the figures read the columns and rows they need
    folder = rundir.check_figures_folder(Path(directory) / rundir.PLOTS_DIR)
    with folder_lock(directory):  # not while a run replaces the folder
        return plot_results(results, folder)
