"""Chosen learning curves of one or several runs overlaid in one figure, each with its 95% band.

The curves are made exactly as ``learning_curves.png`` makes them
(:func:`tdlab.plots.learning_curves.curve`: each seed smoothed by a rolling mean
over ~2% of its episodes, then the mean over seeds and a bootstrap band), so an
overlaid curve and the run's own figure agree.  Runs are told apart by line
style as well as colour, so the figure reads in greyscale and for colour-blind
readers.
"""

from __future__ import annotations

import io

from tdlab.plots.learning_curves import curve, smoothing_window
from tdlab.plots.style import DPI, colormap, subplots
from tdlab.report.compare import Choice

LINE_STYLES = ("-", "--", "-.", ":")


def _plain(text: str) -> str:
    """Text for a matplotlib label: a ``$`` would start mathtext, so it is escaped."""
    return text.replace("$", r"\$")


def draw_overlay(choices: list[Choice], several_runs: bool) -> tuple[bytes, str, str]:
    """(PNG bytes, caption, alt text) of the overlaid learning curves of ``choices``."""
    fig, ax = subplots(figsize=(8.0, 4.6))
    colours = colormap("tab10")
    run_keys = list(dict.fromkeys(c.run.key for c in choices))
    windows, seeds, left_out, drawn = set(), set(), [], []
    for i, choice in enumerate(choices):
        results = choice.run.results
        members = results.agents[results.agents["config"] == choice.config]
        healthy = members[members["diverged_episode"].isna()]
        name = f"{choice.run.key}: {choice.label}" if several_runs else choice.label
        if healthy.empty:
            left_out.append(f"{name} (every seed diverged)")
            continue
        # Only this configuration's training returns are read (from a large run's file: only those rows).
        train = results.episode_rows(["agent", "episode", "return"], phase="train", config=choice.config)
        train = train[train["agent"].isin(healthy["agent"])]
        pivot = train.pivot(index="agent", columns="episode", values="return")
        table = pivot.to_numpy()
        x, mean, low, high = curve(table)
        x = pivot.columns.to_numpy()[x]  # episode numbers (record.every keeps every k-th)
        windows.add(smoothing_window(table.shape[1]))
        seeds.add(len(healthy))
        colour = colours(i % 10)
        style = LINE_STYLES[run_keys.index(choice.run.key) % len(LINE_STYLES)]
        diverged = len(members) - len(healthy)
        legend = f"{name} ({len(healthy)} seeds" + (f", {diverged} diverged left out)" if diverged else ")")
        ax.plot(x, mean, color=colour, lw=1.6, ls=style, label=_plain(legend))
        drawn.append(name)
        ax.fill_between(x, low, high, color=colour, alpha=0.18, lw=0)
    ax.set_xlabel("training episode")
    ax.set_ylabel("return")
    ax.grid(alpha=0.3)
    if ax.lines:
        ax.legend(fontsize=8, loc="best")
    ax.set_title("Learning curves of the chosen configurations", fontsize=10)
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=DPI, bbox_inches="tight")
    smoothing = " or ".join(str(w) for w in sorted(windows)) or "—"
    caption = ("Return per training episode (ε-greedy behaviour policy while it learns) of the chosen "
               "configurations: each seed's curve smoothed by a rolling mean over "
               f"{smoothing} episodes (~2% of the run's episodes), then the mean over seeds (line) with its band, the "
               "95% bootstrap confidence interval of the mean over seeds (not the spread of the seeds). "
               "Diverged seeds are left out and counted in the legend."
               + (" Line style tells the runs apart." if several_runs and len(run_keys) > 1 else "")
               + (f" Not drawn: {'; '.join(left_out)}." if left_out else ""))
    seeds_text = " or ".join(str(s) for s in sorted(seeds)) or "no"
    alt = (f"Line chart of the return per training episode of {len(drawn)} chosen configuration"
           f"{'s' if len(drawn) != 1 else ''} ({'; '.join(drawn)}), "
           f"mean over {seeds_text} seeds with 95% confidence bands")
    return buffer.getvalue(), caption, alt
