"""Steps per episode on a log axis: how fast each configuration learns to reach a goal.

The figure of Sutton & Barto's Mountain Car experiments (Figure 10.2) and of
the well-known linear-function-approximation notebook: an episode that ends
sooner is a better policy, and the log axis shows the early thousand-step
episodes and the late hundred-step ones in one picture.  One line per
configuration, the mean over seeds with a 95% bootstrap band.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from tdlab.plots.style import BAND, caption, plt, save
from tdlab.results.stats import bootstrap_ci


def plot_steps_per_episode(episodes: pd.DataFrame, agents: pd.DataFrame, path: Path, title: str = "",
                           cap: int | None = None) -> Path:
    """Mean steps per training episode over the seeds of each configuration (diverged seeds left out)."""
    train = episodes[episodes["phase"] == "train"]
    fig, ax = plt.subplots(figsize=(7.0, 4.2))
    configs = agents.drop_duplicates("config")
    colours = plt.get_cmap("tab10")
    for n, (_, config) in enumerate(configs.iterrows()):
        members = agents[agents["config"] == config["config"]]
        healthy = members[members["diverged_episode"].isna()]
        name = str(config["label"])
        if len(healthy) < len(members):
            name += f" — {len(members) - len(healthy)}/{len(members)} seeds diverged"
        if healthy.empty:
            ax.plot([], [], linestyle="none", marker="x", color=colours(n % 10), label=name)
            continue
        table = train[train["agent"].isin(healthy["agent"])].pivot(index="agent", columns="episode",
                                                                   values="length")
        steps = table.to_numpy(dtype=float)
        low, high = bootstrap_ci(steps)
        x = table.columns.to_numpy() + 1
        ax.plot(x, steps.mean(axis=0), color=colours(n % 10), lw=1.4, label=name)
        ax.fill_between(x, low, high, color=colours(n % 10), alpha=0.2, lw=0)
    if cap is not None:
        ax.axhline(cap, color="0.5", lw=0.8, ls=":", label=f"step cap ({cap})")
    ax.set_yscale("log")
    ax.set_xlabel("training episode")
    ax.set_ylabel("steps per episode (log scale)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="upper right")
    n_seeds = int(agents.groupby("config").size().max())
    ax.set_title(f"{title} — steps per episode, mean over {n_seeds} seeds", fontsize=10)
    fig.tight_layout()
    caption(fig, f"Steps of each training episode (the behaviour policy while it learns), unsmoothed, averaged "
                 f"over seeds; {BAND}. An episode at the cap did not reach the goal. Diverged seeds are left out "
                 "and counted in the legend.")
    return save(fig, path)
