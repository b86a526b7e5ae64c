"""Cliff walking: the compiled kernel behind Gymnasium's ``CliffWalking-v1`` (S&B 2018, Example 6.6).

A 4 × 12 grid.  The walk starts in the bottom-left cell (row 3, column 0) and
ends on reaching the bottom-right cell (row 3, column 11); the cells between
them (row 3, columns 1 … 10) are the cliff.  The kernel reproduces
``gymnasium.envs.toy_text.cliffwalking.CliffWalkingEnv`` (Gymnasium 1.x):
the same moves, rewards, termination and start, and its ``is_slippery``
option.

| Action | Meaning    |
|--------|------------|
| 0      | move up    |
| 1      | move right |
| 2      | move down  |
| 3      | move left  |

Observation: the cell index ``row · 12 + column`` (``Discrete(48)``); the
start is 36, the goal 47.  Reward: −1 per step; −100 for stepping into the
cliff, which sends the walker back to the start without ending the episode.
A move off the grid leaves the walker where it is (and costs −1).  Episode
end: termination on reaching the goal.  Like Gymnasium's, the environment has
no step cap of its own: a study must set ``env.max_episode_steps``.

``is_slippery``: the walker moves in the intended direction, or in one of
the two perpendicular ones, ``(a − 1) mod 4`` or ``(a + 1) mod 4``, each with
probability 1/3, chosen as Gymnasium's ``categorical_sample`` chooses from one
uniform u: the first outcome whose cumulative probability (1/3, 1/3 + 1/3, 1)
exceeds u.  The kernel's ``step`` has no random stream, so ``reset`` draws a
53-bit key from the agent's stream and the episode's k-th step takes uniform
k of the SplitMix64 sequence seeded by that key
(:func:`tdlab.streams.counter_uniform`).  Not slippery, the kernel
draws nothing (Gymnasium's env still draws one uniform per step and ignores it).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from tdlab.streams import counter_uniform, draw_key
from tdlab.envs.shapes import cliff_walking_states as n_states_of  # noqa: F401  (light: the estimate reads it)

N_ROWS = 4
N_COLS = 12
N_CELLS = N_ROWS * N_COLS
START = (N_ROWS - 1) * N_COLS  # 36: row 3, column 0
GOAL = N_CELLS - 1  # 47: row 3, column 11
STEP_REWARD = -1.0
CLIFF_REWARD = -100.0

STATE_DIM = 3
OBS_DIM = 1
N_ACTIONS = 4
UP, RIGHT, DOWN, LEFT = 0, 1, 2, 3
ACTION_NAMES = ("up", "right", "down", "left")

#: No per-episode statistics (the return tells how often the walker fell: −100 each time).
STATS: tuple[str, ...] = ()

# The state vector.
S_CELL = 0  # row · 12 + column
S_KEY = 1  # is_slippery: this episode's key of the slip draws
S_STEP = 2  # is_slippery: steps taken this episode (the counter of the slip draws)

# The parameter vector.
P_SLIPPERY = 0
N_PARAMS = 1

# categorical_sample's cumulative probabilities of the three slippery outcomes, as numpy sums them.
CUMULATIVE_1 = 1.0 / 3.0
CUMULATIVE_2 = 1.0 / 3.0 + 1.0 / 3.0


def make_params(is_slippery: bool = False) -> np.ndarray:
    """The kernel's parameter vector, from the environment's keyword arguments."""
    from tdlab.errors import UserError
    from tdlab.excerpt import excerpt

    if not isinstance(is_slippery, (bool, np.bool_)):
        raise UserError(f"env.is_slippery: needs true or false (got {excerpt(is_slippery)})")
    return np.array([1.0 if is_slippery else 0.0])


@njit(cache=True)
def reset(params, state, rng):
    """Every walk starts at cell 36; a slippery one also draws its key from ``rng``."""
    state[S_CELL] = START
    state[S_STEP] = 0.0
    state[S_KEY] = draw_key(rng) if params[P_SLIPPERY] != 0.0 else 0.0


@njit(cache=True)
def observe(params, state, obs):
    obs[0] = state[S_CELL]


@njit(cache=True)
def slip(action, u):
    """The direction actually taken for intended ``action`` and uniform ``u`` (slippery grid)."""
    if u < CUMULATIVE_1:
        return (action + 3) % 4  # (a − 1) mod 4
    if u < CUMULATIVE_2:
        return action
    return (action + 1) % 4


@njit(cache=True)
def step(params, state, action):
    """Move one cell (clipped to the grid); return ``(reward, terminated)``."""
    move = action
    if params[P_SLIPPERY] != 0.0:
        move = slip(action, counter_uniform(state[S_KEY], state[S_STEP]))
        state[S_STEP] += 1.0
    cell = int(state[S_CELL])
    row, col = cell // N_COLS, cell % N_COLS
    if move == UP:
        row = max(row - 1, 0)
    elif move == RIGHT:
        col = min(col + 1, N_COLS - 1)
    elif move == DOWN:
        row = min(row + 1, N_ROWS - 1)
    else:
        col = max(col - 1, 0)
    if row == N_ROWS - 1 and 0 < col < N_COLS - 1:  # the cliff: back to the start
        state[S_CELL] = START
        return CLIFF_REWARD, False
    state[S_CELL] = row * N_COLS + col
    return STEP_REWARD, row * N_COLS + col == GOAL


@njit(cache=True)
def stats_reset(params, state, stats):
    """No statistics (``STATS`` is empty); here for the kernel module contract."""


@njit(cache=True)
def stats_update(params, state, terminated, stats):
    """No statistics (``STATS`` is empty); here for the kernel module contract."""


# ----------------------------------------------------------------- engine part
# The contract every compiled environment fulfils (see ``tdlab.envs.compiled``).


@njit(cache=True)
def kernel_reset(params, state, obs, rng):
    reset(params, state, rng)
    observe(params, state, obs)


@njit(cache=True)
def kernel_step(params, state, action, obs):
    reward, terminated = step(params, state, action)
    observe(params, state, obs)
    return reward, terminated


@njit(cache=True)
def kernel_stats_reset(params, state, stats):
    stats_reset(params, state, stats)


@njit(cache=True)
def kernel_stats_update(params, state, terminated, stats):
    stats_update(params, state, terminated, stats)
