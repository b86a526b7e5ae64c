"""Mountain car: Gymnasium's ``MountainCar-v0`` and ``tdlab/MountainCarHills-v0``.

An under-powered car must rock back and forth to climb to the goal (Moore,
1990).  One kernel serves both environments: with the standard terrain and
bounds it reproduces ``gymnasium.envs.classic_control.MountainCarEnv`` to the
last bit; ``tdlab/MountainCarHills-v0`` runs the same law of motion on a
terrain given as data (see :mod:`tdlab.envs.terrain`).

| Action | Meaning              |
|--------|----------------------|
| 0      | accelerate left      |
| 1      | don't accelerate     |
| 2      | accelerate right     |

| Observation | Meaning  | MountainCar-v0  | MountainCarHills-v0 (default) |
|-------------|----------|-----------------|-------------------------------|
| 0           | position | [−1.2, 0.6]     | [−1.2, 4.0]                   |
| 1           | velocity | [−0.07, 0.07]   | [−0.09, 0.09]                 |

Law of motion per step: ``v ← clip(v + (a − 1)·0.001 − 0.0025·s(x), ±max_speed)``,
``x ← clip(x + v, bounds)``, and ``v ← 0`` when the car hits the left bound
moving left; ``s(x) = cos(3x)`` on the standard terrains.

Rewards (``reward``):

| variant     | each step                    | on reaching the goal  |
|-------------|------------------------------|-----------------------|
| gymnasium   | −1                           | −1 (Gymnasium's own)  |
| default     | −1                           | 0                     |
| shaped      | position + 0.5               | position + 0.5 + 1    |
| potential   | −1 + F                       | 0 + F                 |

``potential`` is the ``default`` reward plus potential-based shaping (Ng,
Harada & Russell, 1999): ``F = γ·Φ(s′) − Φ(s)``, with ``Φ = 0`` at a terminal
state, for the car's mechanical energy scaled to the goal's height::

    E(x, v) = v²/2 + U(x),   U(x) = GRAVITY · h(x) / 1.35
    Φ(x, v) = potential_scale · (E(x, v) − U_min) / (U(goal) − U_min)

``U`` is the potential energy of the law of motion below (``dv = −dU/dx`` per
unit of ``dx = v``), so with the engine idle ``E`` is nearly conserved; ``U_min``
is the lowest ``U`` on the track.  ``Φ`` is 0 at rest at the lowest point and
``potential_scale`` at rest on the goal.  Shaping of this form leaves the
optimal policies unchanged for the discount γ it uses (``potential_gamma``;
tdlab fills in the learner's γ).

``MountainCar-v0`` without ``reward`` is Gymnasium's; the hills environment
defaults to ``default``.  Start: position uniform in [−0.6, −0.4], velocity 0.
Episode end: termination when ``position ≥ goal_position`` and ``velocity ≥
goal_velocity``; truncation by the step cap (200 for v0, 500 for the hills).
Episode statistics: ``success`` (the goal was reached) and ``max_position``.
``terminate_at_goal: false`` lets the episode go on after the goal (until the
cap), the goal step's reward paid on every step spent there: a set-up some
implementations used, kept to measure what it changes.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from numba import njit

from tdlab.streams import uniform
from tdlab.envs import terrain as terrains
from tdlab.envs.rendered_env import RenderedEnv

FORCE = 0.001
GRAVITY = 0.0025
RESET_LOW, RESET_HIGH = -0.6, -0.4

STATE_DIM = 2
OBS_DIM = 2
N_ACTIONS = 3
ACTION_NAMES = ("left", "none", "right")

REWARDS = {"gymnasium": 0, "default": 1, "shaped": 2, "potential": 3}

P_MIN_POSITION, P_MAX_POSITION, P_MAX_SPEED, P_GOAL_POSITION, P_GOAL_VELOCITY, P_REWARD = range(6)
P_TERRAIN = 6
#: Potential-based shaping: scale, γ, U_min, U(goal) − U_min.
P_POTENTIAL = P_TERRAIN + terrains.TERRAIN_PARAMS
P_TERMINATE_AT_GOAL = P_POTENTIAL + 4  # 1: reaching the goal ends the episode (Gymnasium's); 0: it goes on
N_PARAMS = P_POTENTIAL + 5
POTENTIAL_SCALE = 10.0  # Φ at rest on the goal, in units of the per-step reward

#: Per-episode statistics the kernel records (columns of the episodes table).
STATS = ("success", "max_position")


def make_params(terrain_spec="mountaincar", min_position=-1.2, max_position=0.6, max_speed=0.07,
                goal_position=0.5, goal_velocity=0.0, reward="gymnasium", potential_scale=POTENTIAL_SCALE,
                potential_gamma=1.0, terminate_at_goal=True) -> np.ndarray:
    """The kernel's parameter vector; bad values raise a UserError naming them."""
    from tdlab.errors import UserError

    kind, hills = terrains.parse_terrain(terrain_spec)
    values = dict(min_position=min_position, max_position=max_position, max_speed=max_speed,
                  goal_position=goal_position, goal_velocity=goal_velocity)
    for name, value in values.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise UserError(f"env.{name}: needs a finite number (got {value!r})")
    if not min_position < max_position:
        raise UserError(f"env.min_position: must be below max_position (got {min_position} ≥ {max_position})")
    if max_speed <= 0:
        raise UserError(f"env.max_speed: must be > 0 (got {max_speed})")
    if not min_position < goal_position <= max_position:
        raise UserError(f"env.goal_position: {goal_position} is outside the position range "
                        f"({min_position}, {max_position}]")
    if not (min_position <= RESET_LOW and RESET_HIGH < goal_position):
        raise UserError(f"env.min_position: the start interval [{RESET_LOW}, {RESET_HIGH}] must lie inside the track")
    if reward not in REWARDS:
        raise UserError(f"env.reward: unknown reward variant {reward!r} (choose from {', '.join(REWARDS)})")
    params = np.zeros(N_PARAMS)
    params[:P_TERRAIN] = (min_position, max_position, max_speed, goal_position, goal_velocity, REWARDS[reward])
    params[P_TERRAIN:P_POTENTIAL] = terrains.terrain_params(kind, hills)
    for name, value in (("potential_scale", potential_scale), ("potential_gamma", potential_gamma)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise UserError(f"env.{name}: needs a finite number (got {value!r})")
    if not 0.0 <= potential_gamma <= 1.0:
        raise UserError(f"env.potential_gamma: a discount in [0, 1] (got {potential_gamma})")
    block = params[P_TERRAIN:P_POTENTIAL]
    u_min = lowest_potential_energy(block, np.linspace(min_position, max_position, 20001))
    u_range = potential_energy(block, goal_position) - u_min
    if reward == "potential" and not u_range > 0:
        raise UserError("env.reward: potential shaping needs the goal above the track's lowest point")
    params[P_POTENTIAL:P_TERMINATE_AT_GOAL] = (potential_scale, potential_gamma, u_min, u_range if u_range > 0 else 1.0)
    if not isinstance(terminate_at_goal, bool):
        raise UserError(f"env.terminate_at_goal: true or false (got {terminate_at_goal!r})")
    params[P_TERMINATE_AT_GOAL] = 1.0 if terminate_at_goal else 0.0
    return params


@njit(cache=True)
def potential_energy(block, x):
    """U(x) = GRAVITY · h(x) / 1.35: the law of motion's potential energy per unit mass."""
    return GRAVITY * terrains.height(block, x) / terrains.SLOPE_SCALE


@njit(cache=True)
def lowest_potential_energy(block, track):
    """min over the points of ``track`` of U(x): the zero of the potential (one compiled loop, not 20,001 calls)."""
    lowest = np.inf
    for x in track:
        lowest = min(lowest, potential_energy(block, x))
    return lowest


@njit(cache=True)
def potential(params, position, velocity):
    """Φ(x, v) = scale · (v²/2 + U(x) − U_min) / (U(goal) − U_min)."""
    p = P_POTENTIAL
    energy = 0.5 * velocity * velocity + potential_energy(params[P_TERRAIN:P_POTENTIAL], position)
    return params[p] * (energy - params[p + 2]) / params[p + 3]


def make_v0_params(goal_velocity=0.0, reward="gymnasium", potential_scale=POTENTIAL_SCALE,
                   potential_gamma=1.0, terminate_at_goal=True) -> np.ndarray:
    """``MountainCar-v0``: the standard terrain and bounds."""
    return make_params(goal_velocity=goal_velocity, reward=reward, potential_scale=potential_scale,
                       potential_gamma=potential_gamma, terminate_at_goal=terminate_at_goal)


def hills_defaults(terrain_spec=terrains.DEFAULT_HILLS) -> dict:
    """Default bounds of the hills environment; the goal is the last hill's peak."""
    _, hills = terrains.parse_terrain(terrain_spec)
    return dict(min_position=-1.2, max_position=4.0, max_speed=0.09,
                goal_position=hills[-1][0] if hills else 0.5)


def make_hills_params(terrain=terrains.DEFAULT_HILLS, min_position=None, max_position=None, max_speed=None,
                      goal_position=None, goal_velocity=0.0, reward="default", potential_scale=POTENTIAL_SCALE,
                      potential_gamma=1.0, terminate_at_goal=True) -> np.ndarray:
    """``tdlab/MountainCarHills-v0``: a terrain with defaults from :func:`hills_defaults`."""
    kind, _ = terrains.parse_terrain(terrain)
    defaults = hills_defaults(terrain) if kind == "hills" else dict(
        min_position=-1.2, max_position=0.6, max_speed=0.07, goal_position=0.5)
    given = dict(min_position=min_position, max_position=max_position, max_speed=max_speed,
                 goal_position=goal_position)
    merged = {k: (defaults[k] if v is None else v) for k, v in given.items()}
    return make_params(terrain, goal_velocity=goal_velocity, reward=reward, potential_scale=potential_scale,
                       potential_gamma=potential_gamma, terminate_at_goal=terminate_at_goal, **merged)


@njit(cache=True)
def reset(params, state, rng):
    """Position uniform in [−0.6, −0.4], velocity 0."""
    state[0] = RESET_LOW + (RESET_HIGH - RESET_LOW) * uniform(rng)
    state[1] = 0.0


@njit(cache=True)
def observe(state, obs):
    """The observation Gymnasium returns: the float64 state rounded to float32."""
    obs[0] = np.float64(np.float32(state[0]))
    obs[1] = np.float64(np.float32(state[1]))


@njit(cache=True)
def step(params, state, action):
    """One step of the law of motion in place; return ``(reward, terminated)``."""
    position = state[0]
    velocity = state[1]
    kind = params[P_REWARD]
    phi = potential(params, position, velocity) if kind == 3.0 else 0.0
    max_speed = params[P_MAX_SPEED]
    min_position = params[P_MIN_POSITION]
    velocity += (action - 1) * FORCE + terrains.slope_factor(params[P_TERRAIN:P_POTENTIAL], position) * (-GRAVITY)
    velocity = min(max(velocity, -max_speed), max_speed)
    position += velocity
    position = min(max(position, min_position), params[P_MAX_POSITION])
    if position == min_position and velocity < 0:
        velocity = 0.0
    state[0] = position
    state[1] = velocity
    at_goal = position >= params[P_GOAL_POSITION] and velocity >= params[P_GOAL_VELOCITY]
    terminated = at_goal and params[P_TERMINATE_AT_GOAL] != 0.0
    if kind == 3.0:  # default + F, F = γ Φ(s') − Φ(s) and Φ(terminal) = 0
        phi_next = 0.0 if terminated else potential(params, position, velocity)
        return (0.0 if at_goal else -1.0) + params[P_POTENTIAL + 1] * phi_next - phi, terminated
    if kind == 2.0:  # shaped
        reward = position + 0.5
        if at_goal:
            reward += 1.0
    elif kind == 1.0 and at_goal:  # default: the goal step costs nothing
        reward = 0.0
    else:
        reward = -1.0
    return reward, terminated


@njit(cache=True)
def stats_reset(state, stats):
    stats[0] = 0.0
    stats[1] = state[0]


@njit(cache=True)
def stats_update(params, state, terminated, stats):
    """``success``: the goal was reached (at any step, also when reaching it does not end the episode)."""
    if state[0] >= params[P_GOAL_POSITION] and state[1] >= params[P_GOAL_VELOCITY]:
        stats[0] = 1.0
    if state[0] > stats[1]:
        stats[1] = state[0]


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
    stats_reset(state, stats)


@njit(cache=True)
def kernel_stats_update(params, state, terminated, stats):
    stats_update(params, state, terminated, stats)


class MountainCarHillsEnv(RenderedEnv, gym.Env):
    """``tdlab/MountainCarHills-v0``: the mountain car on a terrain given as data.

    Keyword arguments: ``terrain`` (``'mountaincar'``, a named hill set such as
    ``'three-hills'``, or a list of ``[position, height, width]``),
    ``min_position``, ``max_position``, ``max_speed``, ``goal_position``
    (default: the last peak), ``goal_velocity``, ``reward``.  Steps with the
    same kernel the compiled engine runs.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 30}

    def __init__(self, render_mode: str | None = None, **kwargs):
        self.params = make_hills_params(**kwargs)
        low = np.array([self.params[P_MIN_POSITION], -self.params[P_MAX_SPEED]], dtype=np.float32)
        high = np.array([self.params[P_MAX_POSITION], self.params[P_MAX_SPEED]], dtype=np.float32)
        self.observation_space = gym.spaces.Box(low, high, dtype=np.float32)
        self.action_space = gym.spaces.Discrete(N_ACTIONS)
        self.set_render_mode(render_mode)
        self.state = np.zeros(STATE_DIM)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.state = np.array([self.np_random.uniform(low=RESET_LOW, high=RESET_HIGH), 0.0])
        if self.render_mode == "human":
            self.render()
        return self.state.astype(np.float32), {}

    def step(self, action):
        assert self.action_space.contains(action), f"{action!r} ({type(action)}) invalid"
        reward, terminated = step(self.params, self.state, int(action))
        if self.render_mode == "human":
            self.render()
        return self.state.astype(np.float32), float(reward), bool(terminated), False, {}

    def make_renderer(self):
        from tdlab.envs.mountain_car_rendering import MountainCarRenderer

        return MountainCarRenderer(self.params, self.render_mode, self.metadata["render_fps"])
