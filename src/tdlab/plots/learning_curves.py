"""Learning curves: return per training episode, mean over seeds with a 95% band.

One panel per (row key, column key) value pair, one line per hue value, so the
effect of each varied setting can be read at a glance.  A seed that diverged
is never drawn as a curve: the legend says how many seeds diverged, and a
configuration whose seeds all diverged is listed with no line.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from tdlab.results.bootstrap import band
from tdlab.plots.layout import Margins, grid_lines, panel_grid, share_limits, text_width
from tdlab.plots.layout import title as panel_title
from tdlab.plots.style import BAND, MAX_DRAWABLE, NoData, colormap, drawable, facet_keys, save, short

MAX_POINTS = 300  # the band is computed at most at this many episodes


def smoothing_window(n_episodes: int) -> int:
    """Light smoothing: a rolling mean over ~2% of the episodes (odd, at least 1)."""
    return max(1, int(n_episodes * 0.02) | 1)


def curve(returns: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(episodes, mean, low, high) of smoothed per-seed curves ``returns`` (seeds × episodes)."""
    n = returns.shape[1]
    window = smoothing_window(n)
    smooth = pd.DataFrame(returns.T).rolling(window, min_periods=1).mean().to_numpy().T
    idx = np.unique(np.linspace(0, n - 1, min(n, MAX_POINTS)).round().astype(int))
    low, high = band(smooth[:, idx])
    return idx, smooth[:, idx].mean(axis=0), low, high


def _varying(agents: pd.DataFrame, keys: list[str]) -> dict[str, list]:
    return {k: list(dict.fromkeys(agents[k].tolist())) for k in keys}


def plot_learning_curves(episodes: pd.DataFrame, agents: pd.DataFrame, path: Path, hints: dict | None = None,
                         title: str = "", grid_keys: list[str] | None = None) -> Path:
    """Facet the configurations by their keys; a study with ``cases`` draws one line per case.

    The keys a case sets are not a cross product, so they are not facets: the
    ``case`` column is the hue and only ``grid_keys`` make rows and columns.
    """
    hints = dict(hints or {})
    train = episodes[episodes["phase"] == "train"]
    healthy_train = train[train["agent"].isin(agents.loc[agents["diverged_episode"].isna(), "agent"])]
    if healthy_train.empty:
        raise NoData("every agent diverged, so no seed has a learning curve (agents.csv has the episode of each)")
    huge = set(healthy_train.loc[healthy_train["return"].abs() > MAX_DRAWABLE, "agent"])  # finite, yet undrawable
    if huge and healthy_train["agent"].nunique() == len(huge):
        raise NoData(f"every agent's returns go beyond ±{MAX_DRAWABLE:g}, which cannot be drawn")
    key_cols = [c for c in agents.columns if c not in ("agent", "seed", "config", "label", "diverged_episode")]
    if "case" in agents.columns:
        key_cols = ["case"] + [k for k in key_cols if grid_keys is not None and k in grid_keys]
        hints.setdefault("hue", "case")
    varying = _varying(agents, key_cols)
    row_key, col_key, hue_keys = facet_keys(varying, hints)
    row_values = varying[row_key] if row_key else [None]
    col_values = varying[col_key] if col_key else [None]
    evals = episodes[episodes["phase"] == "eval"]
    has_eval = len(evals) > 0 and "trained_episodes" in episodes.columns
    configs = agents.drop_duplicates("config")
    hue_values = list(dict.fromkeys(tuple(r) for r in configs[hue_keys].itertuples(index=False))) if hue_keys else [()]
    colours = colormap("viridis" if len(hue_values) > 6 else "tab10")
    y_range = hints.get("y_range")
    n_seeds = agents.groupby("config").size().max()
    window = smoothing_window(int(healthy_train["episode"].max()) + 1)
    greedy_words = (" Dashed lines with dots: the greedy policy (ε = 0, no learning), mean of the evaluation "
                    "episodes run after that many training episodes." if has_eval else "")
    words = (f"Solid lines: the ε-greedy behaviour policy's return while it learns, smoothed by a rolling mean "
             f"over {window} episodes per seed, then averaged over seeds; {BAND}.{greedy_words} "
             "Diverged seeds are left out and counted in the legend."
             + (f" The y axis is fixed to {y_range[0]:g} … {y_range[1]:g} (plots.learning_curves.y_range): "
                "returns outside it are cut off." if y_range is not None else ""))
    # Every agent's returns by episode, pivoted once (a configuration's rows are then a lookup, not a scan).
    returns = train.pivot(index="agent", columns="episode", values="return")
    recorded = train.assign(_row=True).pivot(index="agent", columns="episode", values="_row").notna()
    headings = [[", ".join(f"{short(k)}={v}" for k, v in ((row_key, rv), (col_key, cv)) if k) for cv in col_values]
                for rv in row_values]
    fig, axes = panel_grid(len(row_values), len(col_values), panel=(4.0, 2.5), caption=words,
                           title=f"{title} — return per training episode, mean over {n_seeds} seeds",
                           panel_titles=[h for row in headings for h in row])
    for r, rv in enumerate(row_values):
        for c, cv in enumerate(col_values):
            ax = axes[r][c]
            mask = np.ones(len(configs), dtype=bool)
            if row_key:
                mask &= (configs[row_key] == rv).to_numpy()
            if col_key:
                mask &= (configs[col_key] == cv).to_numpy()
            for _, config in configs[mask].iterrows():
                hue = tuple(config[k] for k in hue_keys)
                colour = colours(hue_values.index(hue) / max(1, len(hue_values) - 1) if len(hue_values) > 6
                                 else hue_values.index(hue) % 10)
                members = agents[agents["config"] == config["config"]]
                healthy = members[members["diverged_episode"].isna() & ~members["agent"].isin(huge)]
                n_div = int(members["diverged_episode"].notna().sum())
                n_huge = len(members) - len(healthy) - n_div
                name = ", ".join(f"{short(k)}={v}" for k, v in zip(hue_keys, hue)) or str(config["label"])
                if n_div:
                    name += f" — {n_div}/{len(members)} seeds diverged"
                if n_huge:
                    name += f" — {n_huge}/{len(members)} seeds beyond ±{MAX_DRAWABLE:g}"
                if healthy.empty:
                    ax.plot([], [], linestyle="none", marker="x", color=colour, label=name)
                    continue
                ids = returns.index.intersection(healthy["agent"])  # in agent order; none if they have no rows
                pivot = returns.loc[ids, recorded.loc[ids].any(axis=0)]  # the episodes these agents have rows for
                x, mean, low, high = curve(pivot.to_numpy())
                x = pivot.columns.to_numpy()[x]  # episode numbers (record.every keeps every k-th)
                ax.plot(x, mean, color=colour, lw=1.4, label=name)
                ax.fill_between(x, low, high, color=colour, alpha=0.2, lw=0)
                if has_eval:
                    greedy = evals[evals["agent"].isin(healthy["agent"])]
                    if len(greedy):
                        per_seed = greedy.pivot_table(index="agent", columns="trained_episodes", values="return",
                                                      aggfunc="mean")
                        g_low, g_high = band(per_seed.to_numpy())
                        g_x = per_seed.columns.to_numpy()
                        ax.plot(g_x, per_seed.mean(axis=0).to_numpy(), color=colour, lw=1.2, ls="--", marker="o",
                                ms=3, label=f"{name} (greedy)")
                        ax.fill_between(g_x, g_low, g_high, color=colour, alpha=0.12, lw=0)
            panel_title(ax, headings[r][c])
            if r == len(row_values) - 1:
                ax.set_xlabel("training episode")
            if c == 0:
                ax.set_ylabel("return")
            ax.legend(fontsize=7, loc="best")
    if y_range is not None:
        for ax in axes.flat:
            ax.set_ylim(*y_range)
    share_limits(axes)
    grid_lines(axes)
    return save(fig, path)


def plot_final_returns(summary: pd.DataFrame, path: Path, title: str = "") -> Path:
    """Final training return (and test return) of every configuration with its 95% CI."""
    mean = summary["final_return_mean"].to_numpy(float)
    tests = summary["test_return_mean"].to_numpy(float) if "test_return_mean" in summary else np.array([np.nan])
    if not (np.isfinite(mean).any() or np.isfinite(tests).any()):
        raise NoData("no configuration has a final or a test return: every seed diverged")
    if not (drawable(mean[np.isfinite(mean)]) and drawable(tests[np.isfinite(tests)])):
        raise NoData(f"a final or test return lies beyond ±{MAX_DRAWABLE:g}, which cannot be drawn")
    labels = summary["label"].astype(str).tolist()
    y = np.arange(len(labels))
    words = ("Circles: each seed's mean return over its last 10% of training episodes (ε-greedy behaviour), "
             "then the mean over seeds; squares: the greedy test phase (ε = 0, no learning), mean over its "
             "episodes and seeds. Bars: 95% bootstrap CI of the mean over seeds. Diverged seeds are left out "
             "and counted.")
    label_width = max(text_width(label, 7) for label in labels) if labels else 0.0
    fig, axes = panel_grid(1, 1, panel=(6.0, 0.28 * len(labels) + 0.4), title=title, caption=words,
                           margins=Margins(left=max(0.75, label_width + 0.25), right=0.3))
    ax = axes[0, 0]
    err = np.vstack([mean - summary["final_return_ci_low"], summary["final_return_ci_high"] - mean])
    ax.errorbar(mean, y, xerr=np.nan_to_num(err), fmt="o", ms=4, capsize=2, label="training (last 10%)")
    if "test_return_mean" in summary:
        t = summary["test_return_mean"].to_numpy(float)
        t_err = np.vstack([t - summary["test_return_ci_low"], summary["test_return_ci_high"] - t])
        ax.errorbar(t, y + 0.25, xerr=np.nan_to_num(t_err), fmt="s", ms=3, capsize=2, label="greedy test")
    for yi, (m, d) in enumerate(zip(mean, summary["diverged"])):
        if d:
            ax.annotate(f"{d} diverged", (0 if np.isnan(m) else m, yi), fontsize=7, color="crimson",
                        xytext=(6, -3), textcoords="offset points")
    ax.set_yticks(y, labels, fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel("return (mean over seeds, 95% bootstrap CI)")
    ax.grid(alpha=0.3, axis="x")
    ax.legend(fontsize=8)
    return save(fig, path)
