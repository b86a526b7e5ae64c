"""The sweep figure: a summary of training against a varied key, one line per value of another.

Sutton & Barto's Figure 6.3 draws, for each TD rule, the mean return over the
first 100 episodes ("interim") and over the whole long run ("asymptotic")
against the step size α.  ``plots.sweep`` asks for that picture of any study:
``x`` is the varied key on the horizontal axis, ``hue`` the key whose values
are the lines, ``first: N`` the mean over each seed's first N training
episodes and ``last: N`` over its last N (either or both); ``y_range: [low,
high]`` fixes the y axis (points outside it are listed in the caption).  Each point is the
mean over the configuration's seeds of that per-seed mean, with a 95%
bootstrap interval over seeds; the best point of each line is ringed (the
book's solid circles mark the best interim performance).  Diverged seeds are
left out.

:func:`sweep_points` returns the plotted numbers, so tests and users can read
them without the picture.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from tdlab.results.bootstrap import band
from tdlab.plots.style import BAND, NoData, caption, colormap, drawable, save, short, subplots

#: The episode ranges the figure can summarise: hint name → (words, line style, marker).
RANGES = {"first": ("first", "-", "o"), "last": ("last", "--", "s")}


def per_seed_means(episodes: pd.DataFrame, agents: pd.DataFrame, which: str, n: int) -> pd.Series:
    """Each healthy agent's mean training return over its first (``which="first"``) or last ``n`` episodes.

    An agent with fewer than ``n`` training episodes contributes the mean of all of them.
    """
    healthy = agents.loc[agents["diverged_episode"].isna(), "agent"]
    train = episodes[(episodes["phase"] == "train") & episodes["agent"].isin(healthy)]
    train = train.sort_values(["agent", "episode"])
    grouped = train.groupby("agent", sort=True)["return"]
    picked = grouped.head(n) if which == "first" else grouped.tail(n)
    return train.loc[picked.index].groupby("agent")["return"].mean()


def sweep_points(episodes: pd.DataFrame, agents: pd.DataFrame, x: str, hue: str | None,
                 which: str, n: int) -> pd.DataFrame:
    """The points of one range: a row per configuration with ``hue``, ``x``, ``mean``, ``low``, ``high``, ``seeds``.

    ``mean`` is the mean over the configuration's healthy seeds of each seed's mean
    return over its ``which`` (``first`` or ``last``) ``n`` training episodes;
    ``low``/``high`` its 95% percentile-bootstrap interval over seeds.  Rows are
    ordered by hue value, then x value, as they first appear in ``agents``.
    """
    if which not in RANGES:
        raise ValueError(f"which: {which!r} is not one of {', '.join(RANGES)}")
    means = per_seed_means(episodes, agents, which, n)
    rows = []
    for config, members in agents.groupby("config", sort=True):
        values = means.reindex(members["agent"]).dropna().to_numpy(dtype=float)
        first = members.iloc[0]
        row = {"config": int(config), "hue": first[hue] if hue else None, "x": first[x],
               "seeds": len(values), "mean": np.nan, "low": np.nan, "high": np.nan}
        if len(values):
            low, high = band(values[:, None])
            row.update(mean=float(values.mean()), low=float(low[0]), high=float(high[0]))
        rows.append(row)
    table = pd.DataFrame(rows)
    hue_order = {v: k for k, v in enumerate(dict.fromkeys(agents[hue]))} if hue else {None: 0}
    x_order = {v: k for k, v in enumerate(dict.fromkeys(agents[x]))}
    table["_h"] = table["hue"].map(hue_order)
    table["_x"] = table["x"].map(x_order)
    return table.sort_values(["_h", "_x"]).drop(columns=["_h", "_x"]).reset_index(drop=True)


def _positions(values: list) -> tuple[np.ndarray, list | None]:
    """Numeric x values as they are; anything else at 0, 1, 2, … with the values as tick labels."""
    try:
        return np.array([float(v) for v in values]), None
    except (TypeError, ValueError):
        return np.arange(len(values), dtype=float), [str(v) for v in values]


def plot_sweep(episodes: pd.DataFrame, agents: pd.DataFrame, path: Path, hints: dict, title: str = "") -> Path:
    """Draw the sweep figure of ``hints`` (``x``, ``hue``, ``first``, ``last``) into ``path``."""
    x_key, hue_key = hints["x"], hints.get("hue")
    longest = int(episodes.loc[episodes["phase"] == "train", "episode"].max()) + 1
    ranges = [(which, min(int(hints[which]), longest)) for which in RANGES if hints.get(which)]  # as run
    if agents["diverged_episode"].notna().all():
        raise NoData("every agent diverged, so no seed has a mean return to plot")
    all_x = list(dict.fromkeys(agents[x_key]))
    positions, ticks = _positions(all_x)
    where = dict(zip(all_x, positions))
    hue_values = list(dict.fromkeys(agents[hue_key])) if hue_key else [None]
    colours = colormap("tab10")
    fig, ax = subplots(figsize=(7.0, 4.4))
    n_seeds = int(agents.groupby("config").size().max())
    y_range = hints.get("y_range")
    outside: list[str] = []
    for which, n in ranges:
        words, style, marker = RANGES[which]
        table = sweep_points(episodes, agents, x_key, hue_key, which, n)
        if not drawable(table["mean"].dropna()):
            raise NoData("a mean return lies beyond what can be drawn")
        for k, hue in enumerate(hue_values):
            line = table[table["hue"] == hue] if hue_key else table
            line = line.dropna(subset=["mean"])
            if line.empty:
                continue
            xs = np.array([where[v] for v in line["x"]])
            colour = colours(k % 10)
            name = f"{short(hue_key)}={hue}, " if hue_key else ""
            ax.plot(xs, line["mean"], ls=style, marker=marker, ms=4, lw=1.4, color=colour,
                    label=f"{name}{words} {n} episodes")
            ax.fill_between(xs, line["low"], line["high"], color=colour, alpha=0.18, lw=0)
            if y_range is not None:
                off = line[(line["mean"] < y_range[0]) | (line["mean"] > y_range[1])]
                outside += [f"{name}{words} {n} at {short(x_key)}={v}: {m:.1f}" for v, m in zip(off["x"], off["mean"])]
            best = line["mean"].to_numpy().argmax()
            ax.plot(xs[best], line["mean"].iloc[best], marker=marker, ms=10, mfc="none", mec="black", mew=1.2,
                    ls="none")
    if y_range is not None:
        ax.set_ylim(*y_range)
    if ticks is not None:
        ax.set_xticks(positions, ticks, fontsize=8)
    ax.set_xlabel(x_key)
    ax.set_ylabel("mean return per training episode")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    ax.set_title(f"{title} — mean return against {short(x_key)}, {n_seeds} seeds", fontsize=10)
    fig.tight_layout()
    spans = " and ".join(f"{RANGES[w][0]} {n}" for w, n in ranges)
    styles = ", solid: first, dashed: last" if len(ranges) == 2 else ""
    caption(fig, f"Each point: the mean over seeds of each seed's mean return over its {spans} training "
                 f"episodes (ε-greedy behaviour{styles}); {BAND}. Ringed: the best point "
                 "of each line. Diverged seeds are left out."
                 + (f" Off the y axis ({y_range[0]:g} … {y_range[1]:g}): {'; '.join(outside)}." if outside else ""))
    return save(fig, path)
