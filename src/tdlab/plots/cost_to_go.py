"""The cost-to-go −max_a q(s, a) of a linear learner over (position, velocity), at the end of training.

Sutton & Barto's Figure 10.1 and the well-known notebook draw it: with −1 per
step and γ = 1, −max_a q(s, a) estimates the number of steps left to the goal,
so the learned spiral of states the car swings through shows up as a ridge.
One surface per configuration, the mean over its seeds of each seed's
−max_a q on a grid of the observation space.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tdlab.plots.layout import Margins, panel_grid
from tdlab.plots.layout import title as panel_title
from tdlab.plots.style import save

GRID = 40  # points per dimension


def cost_to_go(trained_agents, low, high, n: int = GRID) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(positions, velocities, C)`` with ``C[i, j]`` the mean over agents of −max_a q((p_j, v_i), a)."""
    positions = np.linspace(low[0], high[0], n)
    velocities = np.linspace(low[1], high[1], n)
    VV, PP = np.meshgrid(velocities, positions, indexing="ij")
    grid = np.column_stack([PP.ravel(), VV.ravel()])  # row i·n + j is (p_j, v_i)
    total = np.zeros((n, n))
    for agent in trained_agents:  # the whole grid at once: one call per agent, not one per point
        total -= agent.q_values_many(grid).max(axis=1).reshape(n, n)
    return positions, velocities, total / max(1, len(trained_agents))


def plot_cost_to_go(results, configurations, path: Path, low, high, labels=("position", "velocity"),
                    title: str = "") -> Path:
    """One 3-D surface per configuration of the seeds' mean cost-to-go after training (diverged seeds left out)."""
    from tdlab.agent import trained_agent

    agents = results.agents
    healthy = [agents[(agents["config"] == c.index) & agents["diverged_episode"].isna()] for c in configurations]
    headings = [f"{c.label} ({len(members)} seeds)" for c, members in zip(configurations, healthy)]
    fig, axes = _surfaces_grid(headings, f"{title} — cost-to-go at the end of training",
                               f"Each surface: −max_a q(s, a) of the learned weights after the last training episode "
                               f"on a {GRID} × {GRID} grid of the observation space, averaged over the configuration's "
                               "seeds (diverged seeds left out). With −1 per step and γ = 1 it estimates the steps left "
                               "to the goal.")
    for ax, heading, members in zip(axes, headings, healthy):
        trained = [trained_agent(results, int(a), configurations=configurations) for a in members["agent"]]
        panel_title(ax, heading)
        if trained:
            P, V, C = cost_to_go(trained, low, high)
            PP, VV = np.meshgrid(P, V)
            ax.plot_surface(PP, VV, C, cmap="viridis", linewidth=0, antialiased=True)
        _label_axes(ax, labels)
    return save(fig, path)


#: Intervals between major ticks on each axis of a 3-D panel.  A 3-D axis makes and draws its ticks
#: twice per drawing (grid lines, then labels), about 2 ms of CPU per tick: with matplotlib's default
#: of up to nine ticks the ticks were most of a 42-panel figure's time.
SURFACE_TICKS = 4


def _label_axes(ax, labels) -> None:
    """A 3-D panel's axis labels and its few ticks (:data:`SURFACE_TICKS` intervals per axis)."""
    from tdlab.plots.layout import inside_locator

    ax.set_xlabel(labels[0], fontsize=7)
    ax.set_ylabel(labels[1], fontsize=7)
    ax.set_zlabel("−max_a q(s, a)", fontsize=7)
    ax.tick_params(labelsize=6)
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(inside_locator(SURFACE_TICKS))


def _surfaces_grid(headings: list[str], title: str, caption: str):
    """3-D panels three to a row, laid out once (:func:`tdlab.plots.layout.panel_grid`); the visible axes."""
    n = len(headings)
    cols = min(n, 3)
    fig, grid = panel_grid(-(-n // cols), cols, panel=(4.4, 3.6), title=title, caption=caption,
                           panel_titles=headings, subplot_kw={"projection": "3d"},
                           margins=Margins(left=0.15, right=0.45, bottom=0.1, gap_x=0.35, gap_y=0.15))
    axes = list(grid.flat)
    for ax in axes[n:]:
        ax.set_visible(False)
    return fig, axes[:n]


def snapshot_surfaces(results, configuration, low, high, n: int = GRID) -> tuple[int | None, list[tuple]]:
    """``(agent, [(label, episode, P, V, C), …])``: one run's cost-to-go at each of its snapshot moments.

    The run is the configuration's first healthy seed (the book's Figure 10.1
    is one run).  A snapshot stores the weights ``w`` only; tile-coded agents
    read them through the run's final index hash table, which gives the values
    the weights had at that moment: indices are handed out in insertion order
    and never move, and a tile first met after the snapshot still had its
    initial weight 0 then (exact while the table never filled: ``iht_counts``'
    overfull count is 0; after that, colliding tiles share weights).
    """
    import dataclasses

    from tdlab.agent import trained_agent

    agents = results.agents
    members = agents[(agents["config"] == configuration.index) & agents["diverged_episode"].isna()]
    moments = configuration.study.snapshot_moments()
    if members.empty or not moments:
        return None, []
    agent = int(members.sort_values("seed")["agent"].iloc[0])
    final = trained_agent(results, agent)
    surfaces = []
    for label, episode in moments:
        w = results.snapshots.get(f"{agent}/{label}")
        if w is None:
            continue
        P, V, C = cost_to_go([dataclasses.replace(final, w=np.asarray(w, dtype=float))], low, high, n)
        surfaces.append((label, episode, P, V, C))
    return agent, surfaces


def plot_cost_to_go_snapshots(results, configuration, path: Path, low, high, labels=("position", "velocity"),
                              title: str = "") -> Path:
    """One 3-D surface per snapshot moment of one run of ``configuration`` (S&B Figure 10.1's panels)."""
    from tdlab.plots.style import NoData

    agent, surfaces = snapshot_surfaces(results, configuration, low, high)
    if not surfaces:
        raise NoData(f"configuration {configuration.label!r} has no healthy seed with snapshots")
    headings = [f"after {episode} episode{'s' if episode != 1 else ''}" for _, episode, *_ in surfaces]
    fig, axes = _surfaces_grid(
        headings, f"{title} — cost-to-go of one run: {configuration.label} (agent {agent})",
        f"Each surface: −max_a q(s, a) of one run's weights stored after that many training episodes "
        f"(snapshots), on a {GRID} × {GRID} grid of the observation space; the run is the "
        "configuration's first seed that did not diverge. One z scale per panel, as the book's.")
    for ax, heading, (label, episode, P, V, C) in zip(axes, headings, surfaces):
        PP, VV = np.meshgrid(P, V)
        ax.plot_surface(PP, VV, C, cmap="viridis", linewidth=0, antialiased=True)
        panel_title(ax, heading)
        _label_axes(ax, labels)
    return save(fig, path)
