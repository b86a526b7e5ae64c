"""Cart-pole balancing: the compiled kernel behind Gymnasium's ``CartPole-v0/v1``.

A pole is attached by an un-actuated joint to a cart moving on a frictionless
track; pushing the cart left or right keeps the pole upright (Barto, Sutton &
Anderson, 1983).  The kernel reproduces
``gymnasium.envs.classic_control.CartPoleEnv`` to the last bit: the same
constants, the same order of floating-point operations, the state kept in
float64 and observed as float32.

| Action | Meaning                 |
|--------|-------------------------|
| 0      | push the cart left      |
| 1      | push the cart right     |

| Observation | Meaning                       | Terminates outside |
|-------------|-------------------------------|--------------------|
| 0  x        | cart position (m)             | ±2.4               |
| 1  ẋ        | cart velocity (m/s)           |                    |
| 2  θ        | pole angle (rad)              | ±12° (0.2095 rad)  |
| 3  θ̇        | pole angular velocity (rad/s) |                    |

Reward: +1 every step, the terminating one included (``sutton_barto_reward``:
0 per step and −1 on termination).  Start: every state variable uniform in
(−0.05, 0.05).  Episode end: termination as in the table; truncation by the
step cap (500 for v1, 200 for v0, or the study's ``max_episode_steps``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from tdlab.streams import uniform

GRAVITY = 9.8  # m/s²
MASS_CART = 1.0  # kg
MASS_POLE = 0.1  # kg
TOTAL_MASS = MASS_POLE + MASS_CART
HALF_POLE_LENGTH = 0.5  # m: the pivot-to-centre-of-mass distance
POLE_MASS_LENGTH = MASS_POLE * HALF_POLE_LENGTH
FORCE_MAG = 10.0  # N, the push of either action
TAU = 0.02  # s between state updates (explicit Euler)
THETA_THRESHOLD = 12 * 2 * math.pi / 360  # rad: the pole has fallen beyond this
X_THRESHOLD = 2.4  # m: the cart has left the track beyond this
RESET_HIGH = 0.05  # start state ~ Uniform(−RESET_HIGH, RESET_HIGH)⁴

STATE_DIM = 4
OBS_DIM = 4
N_ACTIONS = 2
ACTION_NAMES = ("push left", "push right")

#: Index of each entry of the parameter vector built by :func:`make_params`.
P_SUTTON_BARTO_REWARD = 0
N_PARAMS = 1


def make_params(sutton_barto_reward: bool = False) -> np.ndarray:
    """The kernel's parameter vector, from Gymnasium's keyword arguments."""
    from tdlab.errors import UserError

    if not isinstance(sutton_barto_reward, bool):
        raise UserError(f"env.sutton_barto_reward: needs true or false (got {str(sutton_barto_reward)[:40]!r})")
    params = np.zeros(N_PARAMS)
    params[P_SUTTON_BARTO_REWARD] = 1.0 if sutton_barto_reward else 0.0
    return params


@njit(cache=True)
def reset(params, state, rng):
    """Draw a start state in place: each variable uniform in (−0.05, 0.05)."""
    for j in range(STATE_DIM):
        state[j] = -RESET_HIGH + 2.0 * RESET_HIGH * uniform(rng)


@njit(cache=True)
def observe(state, obs):
    """The observation Gymnasium returns: the float64 state rounded to float32."""
    for j in range(OBS_DIM):
        obs[j] = np.float64(np.float32(state[j]))


@njit(cache=True)
def step(params, state, action):
    """Advance ``state`` in place by one Euler step; return ``(reward, terminated)``."""
    x = state[0]
    x_dot = state[1]
    theta = state[2]
    theta_dot = state[3]
    force = FORCE_MAG if action == 1 else -FORCE_MAG
    costheta = np.cos(theta)
    sintheta = np.sin(theta)
    temp = (force + POLE_MASS_LENGTH * (theta_dot * theta_dot) * sintheta) / TOTAL_MASS
    thetaacc = (GRAVITY * sintheta - costheta * temp) / (
        HALF_POLE_LENGTH * (4.0 / 3.0 - MASS_POLE * (costheta * costheta) / TOTAL_MASS)
    )
    xacc = temp - POLE_MASS_LENGTH * thetaacc * costheta / TOTAL_MASS
    state[0] = x + TAU * x_dot
    state[1] = x_dot + TAU * xacc
    state[2] = theta + TAU * theta_dot
    state[3] = theta_dot + TAU * thetaacc
    x = state[0]
    theta = state[2]
    terminated = x < -X_THRESHOLD or x > X_THRESHOLD or theta < -THETA_THRESHOLD or theta > THETA_THRESHOLD
    if params[P_SUTTON_BARTO_REWARD] != 0.0:
        reward = -1.0 if terminated else 0.0
    else:
        reward = 1.0
    return reward, terminated


# ----------------------------------------------------------------- engine part
# The contract every compiled environment fulfils (see ``tdlab.envs.compiled``):
# ``kernel_reset`` draws a start state and writes its observation,
# ``kernel_step`` advances one step and writes the next observation, and
# ``kernel_stats_reset`` / ``kernel_stats_update`` keep the per-episode statistics
# named in ``STATS``.  The engine's kernel for a study calls these directly.

#: CartPole records no per-episode statistic.
STATS = ()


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
    pass


@njit(cache=True)
def kernel_stats_update(params, state, terminated, stats):
    pass
