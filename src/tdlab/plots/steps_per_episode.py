"""Steps per episode on a log axis: how fast each configuration learns to reach a goal.

The figure of Sutton & Barto's Mountain Car experiments (Figure 10.2) and of
the well-known linear-function-approximation notebook: an episode that ends
sooner is a better policy, and the log axis shows the early thousand-step
episodes and the late hundred-step ones in one picture.  One line per
configuration, the mean over seeds with a 95% bootstrap band.
``plots.steps_per_episode.episodes: N`` draws the first N training episodes
only (a study whose configurations train for different numbers of episodes,
e.g. one case of 9,000 episodes beside others of 500, compares them over one range).
:func:`steps_curves` returns the plotted numbers; :func:`draw_steps_per_episode`
draws them on a given axes (its y axis is always logarithmic).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from tdlab.results.bootstrap import band
from tdlab.plots.style import BAND, caption, colormap, save, subplots


def steps_curves(episodes: pd.DataFrame, agents: pd.DataFrame, first: int | None = None) -> list[dict]:
    """Per configuration: ``label``, ``seeds``, ``diverged`` and (if a seed is healthy) ``x``, ``mean``, ``low``, ``high``.

    ``x`` is the training episode from 1; ``mean`` the mean over healthy seeds of its
    length; ``first`` keeps the first ``first`` training episodes only.
    """
    train = episodes[episodes["phase"] == "train"]
    if first is not None:
        train = train[train["episode"] < first]
    curves = []
    for _, config in agents.drop_duplicates("config").iterrows():
        members = agents[agents["config"] == config["config"]]
        healthy = members[members["diverged_episode"].isna()]
        item = {"config": int(config["config"]), "label": str(config["label"]), "seeds": len(healthy),
                "diverged": len(members) - len(healthy)}
        if not healthy.empty:
            table = train[train["agent"].isin(healthy["agent"])].pivot(index="agent", columns="episode",
                                                                       values="length")
            steps = table.to_numpy(dtype=float)
            low, high = band(steps)
            item.update(x=table.columns.to_numpy() + 1, mean=steps.mean(axis=0), low=low, high=high)
        curves.append(item)
    return curves


def draw_steps_per_episode(ax, curves: list[dict], cap: int | None = None) -> None:
    """The curves on ``ax``: log y axis, band per configuration, the step cap dotted."""
    colours = colormap("tab10")
    for n, item in enumerate(curves):
        name = item["label"]
        if item["diverged"]:
            name += f" — {item['diverged']}/{item['seeds'] + item['diverged']} seeds diverged"
        if "mean" not in item:
            ax.plot([], [], linestyle="none", marker="x", color=colours(n % 10), label=name)
            continue
        ax.plot(item["x"], item["mean"], color=colours(n % 10), lw=1.4, label=name)
        ax.fill_between(item["x"], item["low"], item["high"], color=colours(n % 10), alpha=0.2, lw=0)
    if cap is not None:
        ax.axhline(cap, color="0.5", lw=0.8, ls=":", label=f"step cap ({cap})")
    ax.set_yscale("log")
    ax.set_xlabel("training episode")
    ax.set_ylabel("steps per episode (log scale)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="upper right")


def plot_steps_per_episode(episodes: pd.DataFrame, agents: pd.DataFrame, path: Path, title: str = "",
                           cap: int | None = None, first: int | None = None) -> Path:
    """Mean steps per training episode over the seeds of each configuration (diverged seeds left out)."""
    curves = steps_curves(episodes, agents, first)
    fig, ax = subplots(figsize=(7.0, 4.2))
    shown = [item for item in curves if "mean" in item]
    longest = max((float(np.max(item["mean"])) for item in shown), default=0.0)
    draw_steps_per_episode(ax, curves, cap if cap is not None and cap < 10 * max(longest, 1.0) else None)
    n_seeds = int(agents.groupby("config").size().max())
    span = f", first {first} episodes" if first is not None else ""
    ax.set_title(f"{title} — steps per episode{span}, mean over {n_seeds} seeds", fontsize=10)
    fig.tight_layout()
    far = "" if cap is None or cap < 10 * max(longest, 1.0) else f" The step cap ({cap}) lies far above and is not drawn."
    caption(fig, f"Steps of each training episode (the behaviour policy while it learns), unsmoothed, averaged "
                 f"over seeds; {BAND}. An episode at the cap did not reach the goal. Diverged seeds are left out "
                 f"and counted in the legend.{far}")
    return save(fig, path)
