"""Maximization bias: Sutton & Barto's (2018) Example 6.7, the task of their Figure 6.5.

Two non-terminal states.  Every episode starts in A.  From A, *right* ends the
episode with reward 0 and *left* moves to B with reward 0; from B, every one
of its ``n_actions_b`` actions ends the episode with a reward drawn from
N(``b_mean``, ``b_std``²), by default N(−0.1, 1).  Going left is worse on
average (−0.1 against 0), yet Q-learning's max over the noisy estimates of
q(B, ·) makes left look better for many episodes; double Q-learning does not
(§6.7).

Actions.  Gymnasium and tdlab's engine give an environment one action count,
so every state has ``max(2, n_actions_b)`` actions (the book's A has two).
In A the actions alternate: **even actions (0, 2, 4, …) go left, odd actions
(1, 3, 5, …) go right**.  For two actions this is the book's A exactly, and
with an even count a uniformly random action in A goes left half the time, as
in the book: an ε-greedy agent that has learned to go right still goes left
with probability ε/2 (5% for ε = 0.1, Figure 6.5's "optimal" line), and ties
at the start are broken half left, half right.  What differs from the book is
that q(A, ·) holds ⌈n/2⌉ separate estimates of left and ⌊n/2⌋ of right, each
updated only when its own action is taken, and the greedy choice in A is a
max over all of them.  So Q-learning keeps going left somewhat longer than in
the book: measured once with a plain NumPy loop (Q-learning, α = 0.1,
ε = 0.1, Q₀ = 0, 2,000 runs), the share of left at episodes 20 / 100 / 200
was 0.94 / 0.46 / 0.14 with the book's two actions in A and
0.94 / 0.63 / 0.23 with this mapping (tdlab's engine, 200 seeds:
0.94 / 0.63 / 0.24).  The other mapping one might pick, action 0 left and
every other action right, keeps q(A, right) a single value in effect but
makes a random action in A go left with probability 1/n, so the start
(0.10 instead of 0.48) and the ε-greedy floor (ε/n instead of ε/2) are
not the book's.  Reproducing the book exactly needs a per-state action
count, which the engine does not have.  With an odd count a random action
in A goes left with probability (n + 1)/(2n).

| Action in A    | Meaning                           |
|----------------|-----------------------------------|
| 0, 2, 4, …     | left: to B, reward 0              |
| 1, 3, 5, …     | right: terminal, reward 0         |

| Action in B    | Meaning                                        |
|----------------|------------------------------------------------|
| any            | terminal, reward ~ N(``b_mean``, ``b_std``²)   |

Observation: ``Discrete(3)``, A = 0, B = 1, and 2 for the terminal state
(observed only on the step that ends the episode, never bootstrapped from).
Statistic ``left_from_a``: 1.0 if the episode's action in A was left, else 0.0
(its mean over seeds is Figure 6.5's "% left actions from A").  Episode end:
termination after one step (right) or two (left); the step cap (100) is never
reached.

Randomness: the kernel's ``step`` takes no random stream (no tdlab kernel's
does), so ``reset`` draws the reward that B will pay this episode.  An episode
takes at most one action in B and B's rewards are independent of the action
and of each other, so the rewards have exactly the book's distribution.  With
``b_std = 0`` nothing is drawn, so the environment is deterministic and does
not advance the agent's stream.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from numba import njit

from tdlab.streams import normal
from tdlab.envs.shapes import maximization_bias_actions as n_actions_of  # noqa: F401  (light: the estimate reads them)
from tdlab.envs.shapes import maximization_bias_states as n_states_of  # noqa: F401

STATE_DIM = 3
OBS_DIM = 1
A, B, TERMINAL = 0, 1, 2
N_OBSERVATIONS = 3

#: Per-episode statistics the kernel records: whether the action in A was left.
STATS = ("left_from_a",)

# The state vector.
S_POSITION = 0  # A, B or TERMINAL
S_WENT_LEFT = 1  # 1.0 once the agent has gone left from A this episode
S_REWARD_B = 2  # the reward B pays this episode (drawn at reset)

# The parameter vector.
P_N_ACTIONS = 0  # actions of every state: max(2, n_actions_b)
P_B_MEAN = 1
P_B_STD = 2
N_PARAMS = 3


def _n_actions(n_actions_b) -> int:
    return max(2, int(n_actions_b))


def make_params(n_actions_b: int = 10, b_mean: float = -0.1, b_std: float = 1.0) -> np.ndarray:
    """The kernel's parameter vector, from the environment's keyword arguments."""
    from tdlab.errors import UserError
    from tdlab.excerpt import excerpt

    if isinstance(n_actions_b, bool) or not isinstance(n_actions_b, (int, float)) or not (
            math.isfinite(n_actions_b) and int(n_actions_b) == n_actions_b and n_actions_b >= 1):
        raise UserError(f"env.n_actions_b: needs a whole number ≥ 1 (got {excerpt(n_actions_b)})")
    for name, value in (("b_mean", b_mean), ("b_std", b_std)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise UserError(f"env.{name}: needs a finite number (got {excerpt(value)})")
    if b_std < 0:
        raise UserError(f"env.b_std: needs a number ≥ 0 (got {excerpt(b_std)})")
    return np.array([float(_n_actions(n_actions_b)), float(b_mean), float(b_std)])


@njit(cache=True)
def reset(params, state, rng):
    """Start in A and draw the reward B pays this episode (no draw when ``b_std`` is 0)."""
    state[S_POSITION] = A
    state[S_WENT_LEFT] = 0.0
    if params[P_B_STD] > 0.0:
        state[S_REWARD_B] = params[P_B_MEAN] + params[P_B_STD] * normal(rng)
    else:
        state[S_REWARD_B] = params[P_B_MEAN]


@njit(cache=True)
def observe(params, state, obs):
    obs[0] = state[S_POSITION]


@njit(cache=True)
def step(params, state, action):
    """Take ``action`` (see the module's tables); return ``(reward, terminated)``."""
    position = state[S_POSITION]
    if position == A:
        if action % 2 == 0:  # left
            state[S_POSITION] = B
            state[S_WENT_LEFT] = 1.0
            return 0.0, False
        state[S_POSITION] = TERMINAL  # right
        return 0.0, True
    if position == B:
        state[S_POSITION] = TERMINAL
        return state[S_REWARD_B], True
    return 0.0, True  # a step after the end (the engine never takes one)


@njit(cache=True)
def stats_reset(params, state, stats):
    stats[0] = 0.0


@njit(cache=True)
def stats_update(params, state, terminated, stats):
    """``left_from_a`` is 1.0 from the step that goes left from A on."""
    stats[0] = state[S_WENT_LEFT]


class MaximizationBiasEnv(gym.Env):
    """Gymnasium face of the maximization-bias kernel (the same functions the engine compiles).

    The kernel's random stream (xoshiro256**, as on the engine) is seeded from
    the environment's ``np_random`` whenever ``reset`` is given a seed.
    """

    metadata = {"render_modes": []}

    def __init__(self, n_actions_b: int = 10, b_mean: float = -0.1, b_std: float = 1.0,
                 render_mode: str | None = None):
        self.params = make_params(n_actions_b, b_mean, b_std)
        self.observation_space = gym.spaces.Discrete(N_OBSERVATIONS)
        self.action_space = gym.spaces.Discrete(int(self.params[P_N_ACTIONS]))
        self.render_mode = render_mode
        self.state = np.zeros(STATE_DIM)
        self._rng: np.ndarray | None = None

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if seed is not None or self._rng is None:
            self._rng = self.np_random.integers(0, 2**64, size=4, dtype=np.uint64, endpoint=False)
            if not self._rng.any():  # pragma: no cover - probability 2**-256
                self._rng[0] = np.uint64(1)
        reset(self.params, self.state, self._rng)
        return int(self.state[S_POSITION]), {}

    def step(self, action):
        reward, terminated = step(self.params, self.state, int(action))
        return int(self.state[S_POSITION]), float(reward), bool(terminated), False, {}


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
