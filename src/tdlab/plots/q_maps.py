"""Q-value maps over a 2-D binned state: one panel per action, and the greedy policy.

For each configuration of a tabular learner on 2-D bins with snapshots, the
figure has one row per moment (the first and the last snapshot: before and
after training) and one column per action showing ``Q(s, a)`` over the grid
(mean over seeds), with the cells where that action is greedy marked by a dot;
a last column shows the greedy policy map (which action is greedy where).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.colors import ListedColormap

from tdlab.envs.labels import action_names, observation_labels
from tdlab.plots.layout import Margins, panel_grid, share_limits
from tdlab.plots.layout import title as panel_title
from matplotlib.patches import Rectangle

from tdlab.plots.style import MAX_DRAWABLE, drawable, save
from tdlab.plots.titles import suffix
from tdlab.plots.value_heatmaps import slug

POLICY_COLOURS = ["#4c72b0", "#dddddd", "#c44e52", "#55a868", "#8172b2", "#ccb974"]


def mean_q_grid(tables: list[np.ndarray], bins: list[int]) -> np.ndarray:
    """Mean over seeds of ``Q[a, s]`` reshaped to ``(actions, bins[0], bins[1])``."""
    return np.mean([t.reshape((t.shape[0], *bins)) for t in tables], axis=0)


#: Room between the action panels and the greedy-action panel for a row's colour bar, inches.
COLOURBAR_ROOM = 0.85


def _row_title(moment: dict) -> str:
    if moment["label"] == "end":
        return "after training"
    return {"0": "before training"}.get(moment["label"], f"episode {moment['episode']}")


def plot_q_maps(results, configurations, folder: Path, skipped: dict[str, str] | None = None) -> list[Path]:
    """One figure per 2-D binned tabular configuration with snapshots; ``skipped`` receives the ones with no data."""
    moments = results.run.get("snapshots") or []
    written = []
    if len(moments) < 1:
        return written
    chosen = [moments[0], moments[-1]] if len(moments) > 1 else moments
    for configuration in configurations:
        study = configuration.study
        if study.features.kind != "bins" or study.learner.kind != "tabular" or len(study.features.bins) != 2:
            continue
        bins, low, high = study.features.bins, study.features.low, study.features.high
        members = results.agents.loc[results.agents["config"] == configuration.index, "agent"].tolist()
        grids = []
        for moment in chosen:
            tables = [results.snapshots.get(f"{a}/{moment['label']}") for a in members]
            tables = [t for t in tables if t is not None and drawable(t)]
            grids.append(mean_q_grid(tables, bins) if tables else None)
        finite = [g for g in grids if g is not None]
        name = f"q_values_{configuration.index:02d}_{slug(configuration.label)}.png"
        if not finite:
            if skipped is not None:
                skipped[name] = (f"neither the first nor the last snapshot has a Q-table that is finite and "
                                 f"within ±{MAX_DRAWABLE:g} (the seeds diverged, or Q is too large to draw)")
            continue
        n_actions = finite[0].shape[0]
        names = action_names(study.env.id, n_actions)
        labels = observation_labels(study.env.id, 2)
        x_edges = np.linspace(low[0], high[0], bins[0] + 1)
        y_edges = np.linspace(low[1], high[1], bins[1] + 1)
        centres_x = (x_edges[:-1] + x_edges[1:]) / 2
        centres_y = (y_edges[:-1] + y_edges[1:]) / 2
        row_titles = [_row_title(moment) for moment in chosen]
        headings = [f"{t}: Q(s, {n})" for t in row_titles for n in names] + [f"{t}: greedy action" for t in row_titles]
        fig, axes = panel_grid(len(chosen), n_actions + 1, panel=(2.9, 2.4), panel_titles=headings,
                               title=(f"{configuration.label} — Q-values (mean over {len(members)} seeds); dots: "
                                      "greedy cells" + suffix(results.run)),
                               caption=("Q(s, a) of each action over the 2-D binned state before and after training, "
                                        "averaged over seeds; a dot marks the cells where that action is greedy for "
                                        "the averaged table (ties to the lowest action); the last column maps the "
                                        "greedy action."),
                               margins=Margins(left=0.9, right=0.2 + COLOURBAR_ROOM, bottom=0.55, gap_x=0.25))
        width = fig.get_figwidth()
        for row in axes:  # the greedy-action column moves right, making room for the row's colour bar
            box = row[n_actions].get_position()
            row[n_actions].set_position([box.x0 + COLOURBAR_ROOM / width, box.y0, box.width, box.height])
        policy_cmap = ListedColormap(POLICY_COLOURS[:n_actions])
        for r, (row_title, Q) in enumerate(zip(row_titles, grids)):
            if Q is None:
                continue
            greedy = Q.argmax(axis=0)
            vmin, vmax = float(Q.min()), float(Q.max())
            for a in range(n_actions):
                ax = axes[r][a]
                mesh = ax.pcolormesh(x_edges, y_edges, Q[a].T, vmin=vmin, vmax=vmax, cmap="viridis", shading="flat")
                gx, gy = np.nonzero(greedy == a)
                ax.scatter(centres_x[gx], centres_y[gy], s=6, c="white", edgecolors="black", linewidths=0.3)
                panel_title(ax, f"{row_title}: Q(s, {names[a]})", 8)
            last = axes[r][n_actions - 1].get_position()
            cax = fig.add_axes([last.x1 + 0.12 / width, last.y0 + 0.05 * last.height, 0.14 / width, 0.9 * last.height])
            fig.colorbar(mesh, cax=cax, label="Q")
            ax = axes[r][n_actions]
            ax.pcolormesh(x_edges, y_edges, greedy.T, cmap=policy_cmap, vmin=-0.5, vmax=n_actions - 0.5,
                          shading="flat")
            panel_title(ax, f"{row_title}: greedy action", 8)
            handles = [Rectangle((0, 0), 1, 1, color=POLICY_COLOURS[a]) for a in range(n_actions)]
            ax.legend(handles, names, fontsize=6, loc="upper left")
        for ax in axes[-1]:
            ax.set_xlabel(labels[0])
        for row in axes:
            row[0].set_ylabel(labels[1])
        share_limits(axes)
        written.append(save(fig, folder / name))
    return written
