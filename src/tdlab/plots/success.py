"""Arrival figures of the robot study: cumulative successes and test success rates.

``plot_cumulative_successes``: for every configuration of a sweep one line —
the number of arrivals so far at each training episode, mean over seeds with a
95% bootstrap band.  ``plot_test_success``: the greedy test-phase success rate
per configuration with its 95% CI.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from tdlab.results.bootstrap import band
from tdlab.plots.style import BAND, NoData, caption, colormap, save, subplots

MAX_POINTS = 300


def cumulative_successes(train: pd.DataFrame) -> np.ndarray:
    """(seeds × episodes) running count of successes, one row per agent."""
    table = train.pivot(index="agent", columns="episode", values="success").fillna(False).to_numpy(dtype=float)
    return np.cumsum(table, axis=1)


def plot_cumulative_successes(episodes: pd.DataFrame, agents: pd.DataFrame, path: Path, title: str = "") -> Path:
    """Arrivals so far per training episode; a seed that diverged is left out (its count would stop short)."""
    healthy = agents.loc[agents["diverged_episode"].isna(), "agent"]
    train = episodes[(episodes["phase"] == "train") & episodes["agent"].isin(healthy)]
    if train.empty:
        raise NoData("every agent diverged, so no seed has a count of arrivals over its training")
    configs = agents.drop_duplicates("config")
    fig, ax = subplots(figsize=(8, 4.8))
    colours = colormap("viridis" if len(configs) > 10 else "tab10")
    for i, (_, config) in enumerate(configs.iterrows()):
        mine = train[train["config"] == config["config"]]
        colour = colours(i / max(1, len(configs) - 1)) if len(configs) > 10 else colours(i % 10)
        n_div = int((agents["config"] == config["config"]).sum() - mine["agent"].nunique())
        label = str(config["label"]) + (f" — {n_div} seeds diverged" if n_div else "")
        if mine.empty:
            ax.plot([], [], linestyle="none", marker="x", color=colour, label=label)
            continue
        counts = cumulative_successes(mine)
        n = counts.shape[1]
        idx = np.unique(np.linspace(0, n - 1, min(n, MAX_POINTS)).round().astype(int))
        low, high = band(counts[:, idx])
        ax.plot(idx, counts[:, idx].mean(axis=0), color=colour, lw=1.4, label=label)
        ax.fill_between(idx, low, high, color=colour, alpha=0.2, lw=0)
    ax.set_xlabel("training episode")
    ax.set_ylabel("cumulative successes (arrivals)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    n_seeds = int(agents.groupby("config").size().max())
    ax.set_title(f"{title} — cumulative successes, mean over {n_seeds} seeds, 95% bootstrap band", fontsize=10)
    caption(fig, f"Arrivals at the target counted over the training episodes (ε-greedy behaviour) of each seed, "
                 f"then averaged over seeds; {BAND}.")
    return save(fig, path)


def plot_test_success(summary: pd.DataFrame, path: Path, title: str = "") -> Path:
    rate = summary["test_success_rate_mean"].to_numpy(float)
    if not np.isfinite(rate).any():
        raise NoData("no configuration has test episodes: every seed diverged before the test phase")
    labels = summary["label"].astype(str).tolist()
    err = np.vstack([rate - summary["test_success_rate_ci_low"], summary["test_success_rate_ci_high"] - rate])
    fig, ax = subplots(figsize=(max(5.0, 0.9 * len(labels) + 2), 4.0))
    x = np.arange(len(labels))
    ax.bar(x, np.nan_to_num(rate), color="tab:green", alpha=0.8)
    ax.errorbar(x, rate, yerr=np.nan_to_num(err), fmt="none", ecolor="black", capsize=3, lw=1)
    for xi, r in zip(x, rate):
        ax.annotate("no test" if np.isnan(r) else f"{r:.0%}", (xi, 0 if np.isnan(r) else r), ha="center", va="bottom", fontsize=8, xytext=(0, 3),
                    textcoords="offset points")
    ax.set_xticks(x, labels, rotation=30 if len(labels) > 4 else 0, ha="right" if len(labels) > 4 else "center",
                  fontsize=8)
    ax.set_ylim(0, 1.1)
    ax.set_ylabel("test-phase success rate (greedy)")
    ax.grid(alpha=0.3, axis="y")
    ax.set_title(f"{title} — success rate in the test phase (95% CI over seeds)", fontsize=10)
    caption(fig, "Share of the greedy test episodes (ε = 0, ties to the lowest action, no learning) that reached "
                 "the target, per seed, then the mean over seeds; bars: 95% bootstrap CI of that mean.")
    return save(fig, path)
