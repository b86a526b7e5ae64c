"""Heatmaps of the state value V(s) = max_a Q(s, a) over two observation dimensions.

For a tabular learner on binned features, ``Q[a, s]`` (action-major, ``s``
the row-major bin index) is reshaped to ``(actions, *bins)``; ``V`` is the
maximum over actions; every dimension but the two shown is averaged out, and
the seeds of a configuration are averaged too.  One figure per configuration,
one panel per snapshot moment, with a shared colour scale and axes in the
observation's physical units (bin edges from the features' bounds).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from tdlab.envs.labels import observation_labels
from tdlab.plots.style import MAX_DRAWABLE, caption, drawable, save, subplots
from tdlab.plots.titles import suffix


def value_map(Q: np.ndarray, bins: list[int], keep: tuple[int, int]) -> np.ndarray:
    """V(s) = max_a Q(s, a) averaged over all dimensions but ``keep``; shape ``(bins[keep[0]], bins[keep[1]])``."""
    V = np.asarray(Q).reshape((Q.shape[0], *bins)).max(axis=0)
    others = tuple(d for d in range(len(bins)) if d not in keep)
    V = V.mean(axis=others) if others else V
    return V if keep[0] < keep[1] else V.T


def slug(text: str) -> str:
    return re.sub(r"[^a-zA-Z0-9]+", "-", text).strip("-").lower() or "config"


def plot_value_heatmaps(results, configurations, folder: Path, hints: dict | None = None,
                        skipped: dict[str, str] | None = None) -> list[Path]:
    """One figure per binned, tabular configuration with snapshots; returns the files written.

    A configuration whose every snapshot table holds a non-finite value (its
    seeds diverged) has no figure; ``skipped`` (if given) receives why.
    """
    hints = hints or {}
    moments = results.run.get("snapshots") or []
    written = []
    for configuration in configurations:
        study = configuration.study
        if study.features.kind != "bins" or study.learner.kind != "tabular" or not moments:
            continue
        bins, low, high = study.features.bins, study.features.low, study.features.high
        if len(bins) < 2:
            continue
        keep = (int(hints.get("x", 0)), int(hints.get("y", 1 if len(bins) == 2 else 2)))
        labels = observation_labels(study.env.id, len(bins))
        members = results.agents.loc[results.agents["config"] == configuration.index, "agent"].tolist()
        maps = []
        for moment in moments:
            tables = [results.snapshots.get(f"{agent}/{moment['label']}") for agent in members]
            tables = [t for t in tables if t is not None and drawable(t)]
            maps.append(np.mean([value_map(t, bins, keep) for t in tables], axis=0) if tables else None)
        finite = [m for m in maps if m is not None]
        name = f"value_heatmaps_{configuration.index:02d}_{slug(configuration.label)}.png"
        if not finite:
            if skipped is not None:
                skipped[name] = (f"no snapshot has a Q-table that is finite and within ±{MAX_DRAWABLE:g} "
                                 "(the seeds diverged, or Q is too large to draw)")
            continue
        vmin, vmax = min(float(m.min()) for m in finite), max(float(m.max()) for m in finite)
        if vmin == vmax:
            vmin, vmax = vmin - 0.5, vmax + 0.5
        x_edges = np.linspace(low[keep[0]], high[keep[0]], bins[keep[0]] + 1)
        y_edges = np.linspace(low[keep[1]], high[keep[1]], bins[keep[1]] + 1)
        fig, axes = subplots(1, len(moments), figsize=(3.3 * len(moments) + 1.2, 3.2), squeeze=False,
                                 sharey=True, constrained_layout=True)
        mesh = None
        for ax, moment, V in zip(axes[0], moments, maps):
            title = {"0": "before training", "1": "after 1 episode", "half": "half-way", "end": "end"}.get(
                moment["label"], f"episode {moment['episode']}")
            ax.set_title(f"{title} (episode {moment['episode']})", fontsize=9)
            ax.set_xlabel(labels[keep[0]])
            if V is None:
                ax.text(0.5, 0.5, "no drawable Q-table", ha="center", va="center", transform=ax.transAxes)
                continue
            mesh = ax.pcolormesh(x_edges, y_edges, V.T, vmin=vmin, vmax=vmax, cmap="viridis", shading="flat")
        axes[0][0].set_ylabel(labels[keep[1]])
        if mesh is not None:
            fig.colorbar(mesh, ax=axes[0].tolist(), label="V(s) = max_a Q(s, a)")
        averaged = ", ".join(labels[d].split(" (")[0] for d in range(len(bins)) if d not in keep)
        fig.suptitle(f"{configuration.label} — mean over {len(members)} seeds"
                     + (f", averaged over {averaged}" if averaged else "") + suffix(results.run), fontsize=10)
        caption(fig, "The state value V(s) = max_a Q(s, a) of each cell of the binned state, from the Q-table stored "
                     "before that training episode ('end': after the last), averaged over the other dimensions' bins "
                     "and over seeds; one colour scale for all panels.")
        written.append(save(fig, folder / name))
    return written
