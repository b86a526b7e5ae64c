"""Windowed returns and how far right the car got: the cliff-climber figures.

``plot_windowed_returns``: per configuration, the average, minimum and maximum
return over consecutive windows of episodes (all seeds pooled), as the study
reports them.  ``plot_max_position``: the furthest position reached in each
episode (mean over seeds with a 95% band) with the goal line.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from tdlab.plots.learning_curves import curve
from tdlab.plots.layout import grid_lines, header_anchor, panel_grid, share_limits
from tdlab.plots.layout import title as panel_title
from tdlab.plots.style import BAND, MAX_DRAWABLE, NoData, drawable, save

DEFAULT_WINDOW = 100


def window_stats(returns: pd.DataFrame, window: int) -> pd.DataFrame:
    """Mean, min and max of ``return`` per window of ``window`` training episodes (seeds pooled)."""
    blocks = (returns["episode"] // window).rename("window")
    grouped = returns.groupby(blocks)["return"]
    table = grouped.agg(["mean", "min", "max"])
    table.index = table.index * window  # the first episode of each window
    return table


def window_stats_by_config(returns: pd.DataFrame, window: int) -> dict:
    """:func:`window_stats` of every configuration at once (one grouping): configuration → its table."""
    keys = [returns["config"], (returns["episode"] // window).rename("window")]
    table = returns.groupby(keys, sort=True)["return"].agg(["mean", "min", "max"])
    out = {}
    for config, rows in table.groupby(level=0, sort=False):
        rows = rows.droplevel(0)
        rows.index = rows.index * window  # the first episode of each window
        out[config] = rows
    return out


def steps(stats: pd.DataFrame, window: int, episodes: int) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Each window of :func:`window_stats` as a flat step across the episodes it spans, for ``plot``/``fill_between``.

    x runs start, end, start, end … (a window spans ``[start, end)``; the last
    one ends at ``episodes``, the number of training episodes, and may be
    shorter); each value is repeated at both ends of its window.
    """
    starts = stats.index.to_numpy()
    x = np.column_stack([starts, np.minimum(starts + window, episodes)]).ravel()
    return x, {name: np.repeat(stats[name].to_numpy(), 2) for name in ("mean", "min", "max")}


def _per_configuration(episodes: pd.DataFrame, agents: pd.DataFrame, title: str, caption: str, ylabel: str,
                       heading=lambda config, rows: str(config["label"])):
    """A figure with one panel per configuration, three to a row, laid out once, and its panels.

    Returns ``(fig, [(ax, config row, its training episodes)])``; ``heading(config, rows)``
    names each panel.  Above the panels a band of :data:`LEGEND_BAND` holds the
    figure's one legend (:func:`_legend`), so no legend covers data.
    :class:`NoData` if no training episode finished at all (every agent diverged in its first one).
    """
    train = episodes[episodes["phase"] == "train"]
    if train.empty:
        raise NoData("no training episode finished: every agent diverged in its first episode")
    configs = [config for _, config in agents.drop_duplicates("config").iterrows()]
    by_config = dict(tuple(train.groupby("config", sort=False)))
    mine = [by_config.get(config["config"], train.iloc[:0]) for config in configs]
    titles = [heading(config, rows) for config, rows in zip(configs, mine)]
    n = len(configs)
    cols = min(n, 3)
    fig, grid = panel_grid(-(-n // cols), cols, panel=(4.6, 2.6), title=title, caption=caption,
                           panel_titles=titles, header=LEGEND_BAND)
    axes = list(grid.flat)
    for ax in axes[n:]:
        ax.set_visible(False)
    for index, (ax, text) in enumerate(zip(axes, titles)):
        panel_title(ax, text)
        if index + cols >= n:  # the lowest panel of its column labels the x axis
            ax.set_xlabel("training episode")
        if index % cols == 0:
            ax.set_ylabel(ylabel)
    fig._tdlab_grid = grid
    return fig, list(zip(axes, configs, mine))


def _legend(fig, handles) -> None:
    """The figure's one legend, in the band between its title and its panels; the panels share their axes' ranges."""
    share_limits(fig._tdlab_grid)
    grid_lines(fig._tdlab_grid)
    fig.legend(handles=handles, loc="upper center", bbox_to_anchor=header_anchor(fig), ncol=len(handles),
               fontsize=8, frameon=False)


#: Height of the band under the windowed figure's title that holds its one legend, inches.
LEGEND_BAND = 0.32


def plot_windowed_returns(episodes: pd.DataFrame, agents: pd.DataFrame, path: Path, window: int = DEFAULT_WINDOW,
                          title: str = "") -> Path:
    """Per configuration, each window's average (line) and min–max (band) return, drawn as a step across its span.

    One legend for all panels, above them: the panels' data stay uncovered.
    """
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    if not drawable(episodes["return"]):
        raise NoData(f"returns go beyond ±{MAX_DRAWABLE:g}, which cannot be drawn")
    words = (f"Training episodes (ε-greedy behaviour policy) in consecutive windows of {window}, each drawn as a "
             "step across the episodes it spans: the line is the average return of the window over every seed's "
             "episodes, the shaded band and dotted lines its minimum and maximum (the spread of single episodes, "
             "not a confidence interval).")
    fig, panels = _per_configuration(
        episodes, agents, f"{title} — return per window of {window} episodes (all seeds pooled)", words, "return")
    train = episodes[episodes["phase"] == "train"]
    stats = window_stats_by_config(train, window)
    for ax, config, mine in panels:
        if mine.empty:
            _nothing(ax, "no finished episode: every seed diverged in its first")
            continue
        x, y = steps(stats[config["config"]], window, int(mine["episode"].max()) + 1)
        ax.fill_between(x, y["min"], y["max"], color="tab:blue", alpha=0.15, lw=0)
        ax.plot(x, y["mean"], color="tab:blue", lw=1.5)
        ax.plot(x, y["min"], color="tab:blue", lw=0.6, ls=":")
        ax.plot(x, y["max"], color="tab:blue", lw=0.6, ls=":")
    handles = [Line2D([], [], color="tab:blue", lw=1.5, label="average of the window"),
               Patch(color="tab:blue", alpha=0.15, lw=0, label="minimum – maximum of its episodes"),
               Line2D([], [], color="tab:blue", lw=0.6, ls=":", label="minimum, maximum")]
    _legend(fig, handles)
    return save(fig, path)


def _nothing(ax, why: str) -> None:
    """Say in an empty panel why it is empty."""
    ax.text(0.5, 0.5, why, ha="center", va="center", fontsize=8, color="crimson", wrap=True, transform=ax.transAxes)


def plot_max_position(episodes: pd.DataFrame, agents: pd.DataFrame, goals: dict[int, float], path: Path,
                      title: str = "") -> Path:
    """``max_position`` per training episode with the goal line, one panel per configuration.

    The panel title gives the share of training episodes that reached the goal, and the goal.
    """
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    def heading(config, rows) -> str:
        rate = rows["success"].mean() if "success" in rows and len(rows) else np.nan
        goal = goals.get(int(config["config"]))
        return (f"{config['label']} — success " + ("—" if np.isnan(rate) else f"{rate:.1%}")
                + (f", goal {goal:g}" if goal is not None else ""))

    words = (f"The furthest position the car reached in each training episode (ε-greedy behaviour), smoothed per "
             f"seed by a rolling mean over ~2% of the episodes, then averaged over seeds; {BAND}. Dashed: the goal. "
             "The panel title gives the share of training episodes that reached it.")
    fig, panels = _per_configuration(episodes, agents,
                                     f"{title} — furthest position per episode (95% bootstrap band)", words,
                                     "max position", heading)
    healthy_agents = agents.loc[agents["diverged_episode"].isna(), "agent"]
    for ax, config, mine in panels:
        healthy = mine[mine["agent"].isin(healthy_agents)]
        pivot = healthy.pivot(index="agent", columns="episode", values="max_position").dropna()
        table = pivot.to_numpy()
        if not len(table):
            _nothing(ax, "no seed finished its training: every seed diverged")
        else:
            x, mean, low, high = curve(table)
            x = pivot.columns.to_numpy()[x]  # episode numbers (record.every keeps every k-th)
            ax.plot(x, mean, color="tab:green", lw=1.3)
            ax.fill_between(x, low, high, color="tab:green", alpha=0.2, lw=0)
        goal = goals.get(int(config["config"]))
        if goal is not None:
            ax.axhline(goal, color="crimson", ls="--", lw=1)
    handles = [Line2D([], [], color="tab:green", lw=1.3, label="furthest position (mean over seeds)"),
               Patch(color="tab:green", alpha=0.2, lw=0, label="95% bootstrap band")]
    if goals:
        handles.append(Line2D([], [], color="crimson", ls="--", lw=1, label="goal"))
    _legend(fig, handles)
    return save(fig, path)
