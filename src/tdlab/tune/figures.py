"""The figures of a tuning: how the search went, which parameters mattered, the objective against each.

``optimization_history.png``: every finished trial's objective in the order
the trials were asked, with the best so far.  ``param_importances.png``:
Optuna's fANOVA importance of each parameter (the share of the objective's
variance it explains).  ``objective_vs_params.png``: one panel per parameter,
each trial's objective against its value (with the 95% bootstrap CI over
seeds when the objective is a mean return), on a log axis for a log range.
Each figure says in its caption what it shows; a figure without enough
trials is not drawn, and ``plots/skipped.txt`` says why.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.ticker import FuncFormatter, NullFormatter

from tdlab.plots.layout import Margins, panel_grid, text_width, title as panel_title
from tdlab.plots.style import NoData, save

HISTORY_FILE = "optimization_history.png"
IMPORTANCES_FILE = "param_importances.png"
PARAMS_FILE = "objective_vs_params.png"
#: What each figure of a tuning folder shows: the captions of the figures and of the report.
CAPTIONS = {
    HISTORY_FILE: "Each dot is one finished trial's objective ({objective}, over {seeds} seeds with the same seeds "
                  "for every trial), in the order the trials were asked; trials of one batch ran together as one "
                  "population. The line is the best objective so far ({direction}).",
    IMPORTANCES_FILE: "Optuna's fANOVA importance of each searched parameter: the share of the objective's variance "
                      "across the finished trials that the parameter explains (a random-forest estimate from "
                      "{trials} trials; it ranks parameters, it is not a test).",
    PARAMS_FILE: "Each finished trial's objective ({objective}) against the value of each searched parameter "
                 "(the other parameters vary too){bars}. The best trial is ringed.",
}


def completed(trials: pd.DataFrame) -> pd.DataFrame:
    """The trials with an objective value, in the order they were asked."""
    return trials[trials["state"] == "COMPLETE"].sort_values("number")


def plot_history(trials: pd.DataFrame, path: Path, *, title: str, objective: str, direction: str, seeds: int) -> Path:
    """Objective per trial (dots, coloured by batch) and the best so far (a step line)."""
    done = completed(trials)
    if done.empty:
        raise NoData("no trial finished with a finite objective")
    caption = CAPTIONS[HISTORY_FILE].format(objective=objective, seeds=seeds, direction=direction)
    fig, axes = panel_grid(1, 1, panel=(6.4, 3.4), title=f"{title} — optimisation history", caption=caption)
    ax = axes[0, 0]
    values = done["value"].to_numpy(dtype=float)
    best = np.maximum.accumulate(values) if direction == "maximize" else np.minimum.accumulate(values)
    ax.scatter(done["number"], values, s=14, c=done["batch"], cmap="viridis", zorder=3, label="trial")
    ax.step(done["number"], best, where="post", color="crimson", lw=1.4, label="best so far")
    ax.set_xlabel("trial", fontsize=9)
    ax.set_ylabel(objective, fontsize=9)
    ax.tick_params(labelsize=8)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best", frameon=False)
    return save(fig, path)


def plot_importances(importances: dict[str, float], path: Path, *, title: str, n_trials: int) -> Path:
    """Horizontal bars of the parameters' importances, the largest on top."""
    if not importances:
        raise NoData("fewer than two finished trials, or every trial has the same objective: no importance to rank")
    names = list(importances)[::-1]
    caption = CAPTIONS[IMPORTANCES_FILE].format(trials=n_trials)
    left = max(text_width(n, 8) for n in names) + 0.25  # the parameters' names beside their bars
    fig, axes = panel_grid(1, 1, panel=(5.6, 0.45 * len(names) + 0.9), title=f"{title} — parameter importances",
                           caption=caption, margins=Margins(left=left))
    ax = axes[0, 0]
    ax.barh(range(len(names)), [importances[n] for n in names], color="tab:blue")
    ax.set_yticks(range(len(names)), names, fontsize=8)
    ax.set_xlim(0, 1)
    ax.set_xlabel("importance (share of the objective's variance)", fontsize=9)
    ax.tick_params(labelsize=8)
    return save(fig, path)


def plot_objective_vs_params(trials: pd.DataFrame, parameters, path: Path, *, title: str, objective: str,
                             direction: str) -> Path:
    """One panel per parameter: each trial's objective against its value (error bars: the CI, where it has one)."""
    done = completed(trials)
    if done.empty:
        raise NoData("no trial finished with a finite objective")
    low_col, high_col = _ci_columns(objective)
    has_ci = low_col in done and high_col in done and done[[low_col, high_col]].notna().all(axis=None)
    bars = ", with its 95% bootstrap CI over seeds" if has_ci else ""
    caption = CAPTIONS[PARAMS_FILE].format(objective=objective, bars=bars)
    n = len(parameters)
    cols = min(n, 3)
    fig, axes = panel_grid(-(-n // cols), cols, panel=(3.6, 2.6), title=f"{title} — objective against each parameter",
                           caption=caption, panel_titles=[p.key for p in parameters])
    best = done.loc[done["value"].idxmax() if direction == "maximize" else done["value"].idxmin()]
    values = done["value"].to_numpy(dtype=float)
    for index, (ax, p) in enumerate(zip(axes.flat, parameters)):
        panel_title(ax, p.key)
        column = f"params.{p.key}"
        x = done[column]
        if p.choices is not None:  # categories at 0, 1, 2 …, named
            positions = {repr(c): i for i, c in enumerate(p.choices)}
            x = np.array([positions[repr(v)] for v in x], dtype=float)
            ax.set_xticks(range(len(p.choices)), [str(c) for c in p.choices], fontsize=7)
            ax.set_xlim(-0.5, len(p.choices) - 0.5)
        else:
            x = x.to_numpy(dtype=float)
            if p.log:
                ax.set_xscale("log")
                ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))  # no mathtext: plain numbers
                ax.xaxis.set_minor_formatter(NullFormatter())
        ax.tick_params(labelsize=8)
        if has_ci:
            low, high = done[low_col].to_numpy(dtype=float), done[high_col].to_numpy(dtype=float)
            ax.errorbar(x, values, yerr=[values - low, high - values], fmt="none", ecolor="0.6", lw=0.8, zorder=2)
        ax.scatter(x, values, s=12, color="tab:blue", zorder=3)
        bx = positions[repr(best[column])] if p.choices is not None else float(best[column])
        ax.scatter([bx], [best["value"]], s=70, facecolors="none", edgecolors="crimson", lw=1.4, zorder=4)
        if index % cols == 0:
            ax.set_ylabel(objective, fontsize=8)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    return save(fig, path)


def _ci_columns(objective: str) -> tuple[str, str]:
    """The trials-table columns of the objective's CI (a mean's), or two names no table has."""
    stem = objective.removesuffix("_mean")
    if stem == objective:
        return "", ""
    return f"summary.{stem}_ci_low", f"summary.{stem}_ci_high"


def draw_all(trials: pd.DataFrame, parameters, importances: dict[str, float], folder: Path, *, title: str,
             objective: str, direction: str, seeds: int) -> tuple[list[Path], dict[str, str]]:
    """Every figure of a tuning into ``folder``: the files drawn and, per figure not drawn, why."""
    drawn, skipped = [], {}
    jobs = {
        HISTORY_FILE: lambda: plot_history(trials, folder / HISTORY_FILE, title=title, objective=objective,
                                           direction=direction, seeds=seeds),
        IMPORTANCES_FILE: lambda: plot_importances(importances, folder / IMPORTANCES_FILE, title=title,
                                                   n_trials=len(completed(trials))),
        PARAMS_FILE: lambda: plot_objective_vs_params(trials, parameters, folder / PARAMS_FILE, title=title,
                                                      objective=objective, direction=direction),
    }
    for name, draw in jobs.items():
        try:
            drawn.append(draw())
        except NoData as why:
            skipped[name] = str(why)
    return drawn, skipped
