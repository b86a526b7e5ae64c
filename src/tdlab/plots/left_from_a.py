"""Sutton & Barto's Figure 6.5: the share of episodes whose action in A was left, per training episode.

On ``tdlab/MaximizationBias-v0`` every episode records ``left_from_a`` (1 if
the agent went left from A, else 0).  The figure is its mean over seeds per
training episode, in percent, one line per configuration, with the share an
ε-greedy agent that has learned "right" still goes left: ε times the share of
A's actions that go left (even actions go left, so ⌈n/2⌉ of n; ε/2 = 5% for
ε = 0.1 and an even action count, the book's "optimal" line).

The band is the 95% percentile bootstrap of the mean over seeds, as in every
tdlab figure, computed exactly rather than by resampling: the mean of n
resampled 0/1 values whose share is p̂ is Binomial(n, p̂)/n, so its 2.5% and
97.5% quantiles are the interval (10,000 seeds × 300 episodes would otherwise
need 2,000 resamples of 3 million values).  :func:`left_share` returns the
plotted numbers.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from tdlab.plots.style import BAND, NoData, caption, colormap, save, subplots
from tdlab.results.stats import CONFIDENCE

COLUMN = "left_from_a"


def binomial_bootstrap_ci(k: np.ndarray, n: int, confidence: float = CONFIDENCE) -> tuple[np.ndarray, np.ndarray]:
    """Percentile-bootstrap interval of the mean of ``n`` 0/1 values of which ``k`` are 1, exactly."""
    from scipy import stats

    tail = (1.0 - confidence) / 2
    p = np.asarray(k, dtype=float) / n
    low = stats.binom.ppf(tail, n, p) / n
    high = stats.binom.ppf(1.0 - tail, n, p) / n
    return np.asarray(low, dtype=float), np.asarray(high, dtype=float)


def left_share(episodes: pd.DataFrame, agents: pd.DataFrame) -> pd.DataFrame:
    """Per configuration and training episode: ``percent`` left from A over its healthy seeds, ``low``, ``high``, ``seeds``."""
    healthy = agents.loc[agents["diverged_episode"].isna(), "agent"]
    train = episodes[(episodes["phase"] == "train") & episodes["agent"].isin(healthy)]
    rows = []
    for config, group in train.groupby("config", sort=True):
        by_episode = group.groupby("episode")[COLUMN]
        k, n = by_episode.sum().to_numpy(), by_episode.size().to_numpy()
        low, high = binomial_bootstrap_ci(k, int(n.max())) if len(set(n)) == 1 else _ragged_ci(k, n)
        rows.append(pd.DataFrame({"config": int(config), "episode": by_episode.sum().index.to_numpy(),
                                  "percent": 100.0 * k / n, "low": 100.0 * low, "high": 100.0 * high,
                                  "seeds": n}))
    if not rows:
        raise NoData("every agent diverged, so no seed has a left-from-A curve")
    return pd.concat(rows, ignore_index=True)


def _ragged_ci(k: np.ndarray, n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pairs = [binomial_bootstrap_ci(np.array([ki]), int(ni)) for ki, ni in zip(k, n)]
    return np.array([p[0][0] for p in pairs]), np.array([p[1][0] for p in pairs])


def optimal_percent(study) -> float | None:
    """The ε-greedy floor of a configuration in percent: ε × ⌈n/2⌉ / n (None for an ε schedule that changes)."""
    from tdlab.envs.maximization_bias import _n_actions

    epsilon = study.exploration.epsilon
    if getattr(epsilon, "kind", None) != "constant":
        return None
    n = _n_actions(study.env.kwargs.get("n_actions_b", 10))
    return 100.0 * float(epsilon.value) * math.ceil(n / 2) / n


def plot_left_from_a(episodes: pd.DataFrame, agents: pd.DataFrame, configurations, path: Path,
                     title: str = "") -> Path:
    """% left actions from A per training episode, one line per configuration, with the ε-greedy optimum."""
    table = left_share(episodes, agents)
    fig, ax = subplots(figsize=(7.0, 4.2))
    colours = colormap("tab10")
    labels = agents.drop_duplicates("config").set_index("config")["label"]
    for n, (config, line) in enumerate(table.groupby("config", sort=True)):
        x = line["episode"].to_numpy() + 1
        ax.plot(x, line["percent"], color=colours(n % 10), lw=1.4,
                label=f"{labels[config]} ({int(line['seeds'].max())} seeds)")
        ax.fill_between(x, line["low"], line["high"], color=colours(n % 10), alpha=0.2, lw=0)
    floors = sorted({f for f in (optimal_percent(c.study) for c in configurations) if f is not None})
    for floor in floors:
        ax.axhline(floor, color="0.3", lw=1.0, ls="--", label=f"optimal (ε-greedy): {floor:g}%")
    ax.set_ylim(0, 100)
    ax.set_xlabel("training episode")
    ax.set_ylabel("% left actions from A")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper right")
    ax.set_title(f"{title} — % left actions from A", fontsize=10)
    fig.tight_layout()
    caption(fig, "The share of seeds whose action in A was left in each training episode (ε-greedy behaviour), "
                 f"in percent; {BAND}, computed exactly (the bootstrap mean of 0/1 values is binomial). Dashed: "
                 "ε × the share of A's actions that go left, the least an ε-greedy agent that prefers right "
                 "can go left.")
    return save(fig, path)
