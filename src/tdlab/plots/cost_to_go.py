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

from tdlab.plots.style import caption, plt, save

GRID = 40  # points per dimension


def cost_to_go(trained_agents, low, high, n: int = GRID) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(positions, velocities, C)`` with ``C[i, j]`` the mean over agents of −max_a q((p_j, v_i), a)."""
    positions = np.linspace(low[0], high[0], n)
    velocities = np.linspace(low[1], high[1], n)
    total = np.zeros((n, n))
    for agent in trained_agents:
        for i, v in enumerate(velocities):
            for j, p in enumerate(positions):
                total[i, j] -= agent.q_values(np.array([p, v])).max()
    return positions, velocities, total / max(1, len(trained_agents))


def plot_cost_to_go(results, configurations, path: Path, low, high, labels=("position", "velocity"),
                    title: str = "") -> Path:
    """One 3-D surface per configuration of the seeds' mean cost-to-go after training (diverged seeds left out)."""
    from tdlab.agent import trained_agent

    agents = results.agents
    n = len(configurations)
    cols = min(n, 3)
    rows = -(-n // cols)
    fig = plt.figure(figsize=(4.6 * cols, 4.0 * rows + 0.4))
    for k, configuration in enumerate(configurations):
        members = agents[(agents["config"] == configuration.index) & agents["diverged_episode"].isna()]
        trained = [trained_agent(results, int(a)) for a in members["agent"]]
        ax = fig.add_subplot(rows, cols, k + 1, projection="3d")
        ax.set_title(f"{configuration.label} ({len(trained)} seeds)", fontsize=9)
        if trained:
            P, V, C = cost_to_go(trained, low, high)
            PP, VV = np.meshgrid(P, V)
            ax.plot_surface(PP, VV, C, cmap="viridis", linewidth=0, antialiased=True)
        ax.set_xlabel(labels[0], fontsize=7)
        ax.set_ylabel(labels[1], fontsize=7)
        ax.set_zlabel("−max_a q(s, a)", fontsize=7)
        ax.tick_params(labelsize=6)
    fig.suptitle(f"{title} — cost-to-go at the end of training", fontsize=10)
    fig.tight_layout()
    caption(fig, f"Each surface: −max_a q(s, a) of the learned weights after the last training episode on a "
                 f"{GRID} × {GRID} grid of the observation space, averaged over the configuration's seeds "
                 "(diverged seeds left out). With −1 per step and γ = 1 it estimates the steps left to the goal.")
    return save(fig, path)
