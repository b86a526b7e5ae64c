"""A deterministic chain: the smallest task whose optimal values are known exactly.

States ``0 … n−1`` in a line; the agent starts in state 0 and the last state
is the goal.  Used to check that tabular Q-learning on the compiled engine
converges to the value-iteration Q* (``tests/test_convergence.py``).

| Action | Meaning                                 |
|--------|-----------------------------------------|
| 0      | step left (state 0 stays where it is)   |
| 1      | step right                              |

Observation: the state index (``Discrete(n_states)``).  Reward: ``goal_reward``
on the step that reaches the goal, else ``step_reward``.  Episode end:
termination on reaching the goal; truncation by the step cap (default 100).
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from numba import njit

from tdlab.envs.shapes import chain_states as n_states_of  # noqa: F401  (light: the estimate reads it)

STATE_DIM = 1
OBS_DIM = 1
N_ACTIONS = 2
ACTION_NAMES = ("left", "right")

#: Per-episode statistics the kernel records: whether the goal was reached.
STATS = ("success",)

P_N_STATES = 0
P_GOAL_REWARD = 1
P_STEP_REWARD = 2
N_PARAMS = 3


def make_params(n_states: int = 10, goal_reward: float = 1.0, step_reward: float = 0.0) -> np.ndarray:
    """The kernel's parameter vector, from the environment's keyword arguments."""
    from tdlab.errors import UserError

    from tdlab.excerpt import excerpt

    if isinstance(n_states, bool) or not isinstance(n_states, (int, float)) or not (
            math.isfinite(n_states) and int(n_states) == n_states and n_states >= 2):
        raise UserError(f"env.n_states: needs a whole number ≥ 2 (got {excerpt(n_states)})")
    for name, value in (("goal_reward", goal_reward), ("step_reward", step_reward)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise UserError(f"env.{name}: needs a finite number (got {excerpt(value)})")
    return np.array([float(n_states), float(goal_reward), float(step_reward)])


@njit(cache=True)
def reset(params, state, rng):
    """Every episode starts in state 0 (``rng`` is unused: the chain is deterministic)."""
    state[0] = 0.0


@njit(cache=True)
def observe(state, obs):
    obs[0] = state[0]


@njit(cache=True)
def step(params, state, action):
    """Move left or right; return ``(reward, terminated)``."""
    goal = params[P_N_STATES] - 1.0
    if action == 1:
        state[0] += 1.0
    elif state[0] > 0.0:
        state[0] -= 1.0
    if state[0] >= goal:
        return params[P_GOAL_REWARD], True
    return params[P_STEP_REWARD], False


# ----------------------------------------------------------------- engine part
# The contract every compiled environment fulfils (see ``tdlab.envs.compiled``):
# ``kernel_reset`` draws a start state and writes its observation,
# ``kernel_step`` advances one step and writes the next observation, and
# ``kernel_stats_reset`` / ``kernel_stats_update`` keep the per-episode statistics
# named in ``STATS``.  The engine's kernel for a study calls these directly.


@njit(cache=True)
def kernel_reset(params, state, obs, rng):
    reset(params, state, rng)
    observe(state, obs)


@njit(cache=True)
def kernel_step(params, state, action, obs):
    reward, terminated = step(params, state, action)
    observe(state, obs)
    return reward, terminated


@njit(cache=True)
def kernel_stats_reset(params, state, stats):
    stats[0] = 0.0


@njit(cache=True)
def kernel_stats_update(params, state, terminated, stats):
    """``success``: the episode ended at the goal."""
    if terminated:
        stats[0] = 1.0


class ChainEnv(gym.Env):
    """Gymnasium face of the chain kernel (the same functions the engine compiles)."""

    metadata = {"render_modes": []}

    def __init__(self, n_states: int = 10, goal_reward: float = 1.0, step_reward: float = 0.0,
                 render_mode: str | None = None):
        self.params = make_params(n_states, goal_reward, step_reward)
        self.observation_space = gym.spaces.Discrete(int(n_states))
        self.action_space = gym.spaces.Discrete(N_ACTIONS)
        self.render_mode = render_mode
        self.state = np.zeros(STATE_DIM)
        self._rng = np.ones(4, dtype=np.uint64)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        reset(self.params, self.state, self._rng)
        return int(self.state[0]), {}

    def step(self, action):
        reward, terminated = step(self.params, self.state, int(action))
        return int(self.state[0]), float(reward), bool(terminated), False, {}
