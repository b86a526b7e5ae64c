"""What a :class:`~tdlab.results.results.Results` shows in Jupyter: its run in a few facts, its table, its curves.

The title is the run's (the study's name, and what a modified run changed:
:func:`tdlab.plots.titles.run_title`); the facts say how big the run was and
how long it simulated; the table is the command line's final table
(:func:`tdlab.results.final_table.final_table`); the figure is the learning
curves, drawn when the summary is first shown (see :func:`learning_curves_png`).
"""

from __future__ import annotations

import pandas as pd

from tdlab.plots.titles import changes, run_title
from tdlab.results.final_table import final_table
from tdlab.notebook.html import html_summary, png_of

#: The alternative text of the embedded figure.
FIGURE_ALT = "learning curves: return per training episode, mean over seeds with a 95% band"


def _configurations(results) -> list:
    """The study's configurations (expanded from ``config``), or [] if it cannot be expanded (a repr never raises)."""
    from tdlab.experiment.study import expand

    try:
        return expand(results.config)[1]
    except Exception:  # noqa: BLE001 - a hand-made or damaged config: the facts that need it are left out
        return []


def _span(values: list[int]) -> str:
    low, high = min(values), max(values)
    return f"{low:,}" if low == high else f"{low:,} … {high:,}"


def facts(results) -> list[tuple[str, str]]:
    """(name, value) pairs: what the run changed, its size, its episodes, its agent-steps and seconds."""
    run, config = results.run, results.config or {}
    listed = changes(run)
    found = [("changed from the study", ", ".join(listed) if listed else "nothing")]
    n_agents = len(results.agents)
    n_configurations = len(results.summary) or run.get("configurations") or 0
    seeds = config.get("seeds")
    if n_configurations and seeds:
        found.append(("configurations × seeds", f"{n_configurations} × {seeds} = {n_agents} agents"))
    configurations = _configurations(results)
    if configurations:
        episodes = _span([c.study.episodes for c in configurations])
        tests = _span([c.study.test_episodes for c in configurations])
        found.append(("episodes per agent", f"{episodes} training, {tests} greedy test"))
    if "agent_steps" in run:
        found.append(("agent-steps", f"{int(run['agent_steps']):,}"))
    if "simulation_seconds" in run:
        rate = run.get("agent_steps_per_second")
        found.append(("simulation", f"{float(run['simulation_seconds']):.1f} s"
                      + (f" ({float(rate):,.0f} agent-steps per second)" if rate else "")))
    if run.get("engine"):
        found.append(("engine", ", ".join(map(str, run["engine"]))))
    if "diverged_episode" in results.agents.columns and n_agents:
        diverged = int(results.agents["diverged_episode"].notna().sum())
        found.append(("diverged", f"{diverged} of {n_agents} agents"))
    return found


def summary_frame(results) -> pd.DataFrame | None:
    """The final table as a DataFrame of text cells (None when the run has no summary)."""
    if results.summary.empty:
        return None
    headers, rows = final_table(results.summary)
    return pd.DataFrame(rows, columns=headers)


def _no_training_rows(results, configurations: list) -> str:
    every = max((c.study.record.every for c in configurations), default=1)
    fewest = min((c.study.episodes for c in configurations), default=0)
    why = (f" (record.every: {every} keeps one training episode in {every}, and an agent trains {fewest})"
           if configurations and every > fewest else "")
    return f"no training episode is in the episodes table{why}, so there is no learning curve"


def learning_curves_png(results) -> tuple[bytes | None, str | None]:
    """``(png, None)``: the run's learning curves as ``tdlab plot`` draws them; ``(None, why)`` when it has none."""
    from tdlab.plots.learning_curves import plot_learning_curves
    from tdlab.plots.rows import figure_rows
    from tdlab.plots.style import NoData

    config = results.config or {}

    def draw(path):
        rows = figure_rows(results, "learning_curves")
        if not (rows["phase"] == "train").any():
            raise NoData(_no_training_rows(results, _configurations(results)))
        hints = (config.get("plots") or {}).get("learning_curves", {})
        return plot_learning_curves(rows, results.agents, path, hints, run_title(config, results.run),
                                    list(config.get("grid") or {}))

    return png_of(draw)


def results_html(results, figure: tuple[bytes | None, str | None]) -> str:
    """The HTML summary of ``results``, with ``figure`` (what :func:`learning_curves_png` returned)."""
    png, why = figure
    return html_summary(run_title(results.config or {}, results.run), facts(results), summary_frame(results), png,
                        no_figure=why, figure_alt=FIGURE_ALT,
                        table_caption="final performance per configuration (over seeds); results.summary has "
                                      "every column")


def results_text(results) -> str:
    """A one-line plain-text description (the ``repr``): the run's title and size."""
    run, config = results.run, results.config or {}
    n_configurations = len(results.summary) or run.get("configurations") or 0
    return (f"<tdlab Results {run_title(config, run)!r}: {n_configurations} configurations, "
            f"{len(results.agents)} agents, {int(run.get('agent_steps', 0)):,} agent-steps>")


def show_html(results) -> str:
    """``Results._repr_html_``: the summary, its figure drawn the first time and kept on the object."""
    if getattr(results, "_notebook_figure", None) is None:
        results._notebook_figure = learning_curves_png(results)
    return results_html(results, results._notebook_figure)
