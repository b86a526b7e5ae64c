"""Collision avoidance for a two-wheeled robot: ``tdlab/CollisionAvoidance-v0``.

A car (35 × 35 px) drives in an arena of walls (a map file, see
:mod:`tdlab.envs.arena`) and must reach a target zone without touching a wall,
sensing the walls with range rays (undergraduate thesis; the real robot had
ultrasonic sensors).

| Action | Meaning                                        |
|--------|------------------------------------------------|
| 0      | forward: move ``speed`` px straight            |
| 1      | left: turn the heading by +``turn``°, then move |
| 2      | right: turn the heading by −``turn``°, then move |

Motion: the heading h is in degrees, 0 = up (−y), positive = counter-clockwise
(left); the car's centre moves by ``speed · (−sin h, −cos h)``.

Observation (floats): ``[ray_1 … ray_n, distance_to_target, angle_to_target_deg]``.
Ray i starts at the car's centre at angle ``h + rays[i]`` and is sampled every
``ray_step`` px up to ``ray_range``; its value is the distance of the first
sample inside a wall (or outside the arena), else ``ray_range``.  The distance
is from the car's centre to the map's ``target_point``; the angle is
``atan2(dx, dy)`` in degrees with ``(dx, dy) = car − target_point``.

Rewards: −0.1 per move; +10 when the car's rectangle overlaps the target zone
(the episode ends, a success); −10 when it overlaps a wall or leaves the arena
(the episode ends).  Arrival is checked first.  The car's rectangle stays
axis-aligned (it is square).  Truncation: the step cap (default 1,000).
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from numba import njit

from tdlab.streams import uniform
from tdlab.envs.arena import Arena, load_arena
from tdlab.envs.rendered_env import RenderedEnv
from tdlab.envs.shapes import THESIS_RAYS  # noqa: F401  (light: the study schema reads it)
from tdlab.envs.shapes import robot_obs_dim as obs_dim_of  # noqa: F401  (light: the estimate reads them)
from tdlab.envs.shapes import robot_samples_per_step as samples_per_step  # noqa: F401

STATE_DIM = 3  # x, y, heading (degrees)
N_ACTIONS = 3
ACTION_NAMES = ("forward", "left", "right")
MAX_RAYS = 8
MAX_WALLS = 32
#: Most samples along one ray (``ray_range / ray_step``): every step marches every ray, so a tiny
#: ``ray_step`` makes one step take hours (``1e-9`` over 300 px: 3·10¹¹ samples per ray).
MAX_RAY_SAMPLES = 100_000
STATS = ("success",)

(P_N_RAYS, P_RANGE, P_STEP, P_SPEED, P_TURN, P_CAR_W, P_CAR_H, P_START_X, P_START_Y, P_START_H,
 P_TARGET_X, P_TARGET_Y, P_TARGET_W, P_TARGET_H, P_POINT_X, P_POINT_Y, P_R_MOVE, P_R_TARGET, P_R_WALL,
 P_ARENA_W, P_ARENA_H, P_N_WALLS) = range(22)
P_RAYS = 22
P_WALLS = P_RAYS + MAX_RAYS
#: The start region: enabled (0/1), then x, y and heading ranges ``[low, high]``.
P_REGION = P_WALLS + 4 * MAX_WALLS
N_PARAMS = P_REGION + 7
#: Draws of a random start pose before the map's own start is used (documented; a region
#: whose free share is too small for this is refused when the environment is made).
START_DRAWS = 1000
MIN_FREE_SHARE = 0.05


def _finite(value, key: str) -> float:
    from tdlab.errors import UserError

    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise UserError(f"env.{key}: needs a finite number (got {value!r})")
    return float(value)


def make_params(map=None, rays=THESIS_RAYS, ray_range=300.0, ray_step=4.0, speed=5.0, turn=10.0,
                reward_move=-0.1, reward_target=10.0, reward_wall=-10.0, start_region=None) -> np.ndarray:
    """The kernel's parameter vector from the environment's keyword arguments (validated)."""
    from tdlab.errors import UserError

    arena = map if isinstance(map, Arena) else load_arena(map)
    if not isinstance(rays, (list, tuple)) or not 1 <= len(rays) <= MAX_RAYS:
        raise UserError(f"env.rays: needs 1 to {MAX_RAYS} angles in degrees (got {rays!r})")
    angles = [_finite(a, f"rays.{i}") for i, a in enumerate(rays)]
    ray_range, ray_step = _finite(ray_range, "ray_range"), _finite(ray_step, "ray_step")
    if ray_range <= 0 or ray_step <= 0 or ray_step > ray_range:
        raise UserError(f"env.ray_step: needs 0 < ray_step ≤ ray_range (got ray_step={ray_step}, ray_range={ray_range})")
    if ray_range / ray_step > MAX_RAY_SAMPLES:
        raise UserError(f"env.ray_step: ray_range / ray_step = {ray_range / ray_step:.3g} samples per ray, more than "
                        f"{MAX_RAY_SAMPLES:,} (got ray_step={ray_step:g}, ray_range={ray_range:g}); every step marches "
                        "every ray, so make ray_step larger")
    speed, turn = _finite(speed, "speed"), _finite(turn, "turn")
    if speed <= 0:
        raise UserError(f"env.speed: must be > 0 (got {speed})")
    if len(arena.walls) > MAX_WALLS:
        raise UserError(f"env.map: at most {MAX_WALLS} walls (got {len(arena.walls)})")
    params = np.zeros(N_PARAMS)
    params[:P_RAYS] = (
        len(angles), ray_range, ray_step, speed, turn, *arena.car, *arena.start, *arena.target,
        *arena.target_point, _finite(reward_move, "reward_move"), _finite(reward_target, "reward_target"),
        _finite(reward_wall, "reward_wall"), arena.width, arena.height, len(arena.walls),
    )
    params[P_RAYS:P_RAYS + len(angles)] = angles
    for i, wall in enumerate(arena.walls):
        params[P_WALLS + 4 * i: P_WALLS + 4 * i + 4] = wall
    if start_region is not None:
        params[P_REGION:P_REGION + 7] = (1.0, *_start_region(start_region, arena))
        _check_free_share(params)
    return params


def _start_region(region, arena: Arena) -> tuple[float, ...]:
    """``{x: [lo, hi], y: [lo, hi], heading: [lo, hi]}`` (heading optional, default the map's) → six numbers."""
    from tdlab.errors import UserError

    if not isinstance(region, dict) or not {"x", "y"} <= set(region) or not set(region) <= {"x", "y", "heading"}:
        raise UserError(f"env.start_region: needs {{x: [low, high], y: [low, high], heading: [low, high]}} "
                        f"(heading optional; got {str(region)[:80]})")
    bounds = {"x": (0.0, arena.width), "y": (0.0, arena.height), "heading": (-360.0, 360.0)}
    values = []
    for key in ("x", "y", "heading"):
        pair = region.get(key, [arena.start[2], arena.start[2]])
        if not isinstance(pair, (list, tuple)) or len(pair) != 2:
            raise UserError(f"env.start_region.{key}: needs [low, high] (got {str(pair)[:80]})")
        low, high = (_finite(v, f"start_region.{key}") for v in pair)
        if not (bounds[key][0] <= low <= high <= bounds[key][1]):
            raise UserError(f"env.start_region.{key}: needs {bounds[key][0]:g} ≤ low ≤ high ≤ {bounds[key][1]:g} "
                            f"(got [{low:g}, {high:g}])")
        values += [low, high]
    return tuple(values)


def _check_free_share(params: np.ndarray) -> None:
    """Refuse a start region where the car fits (no wall, not in the target) in under 5% of its area."""
    from tdlab.errors import UserError

    grid = np.random.default_rng(0).uniform(size=(2000, 2))
    x_lo, x_hi, y_lo, y_hi = params[P_REGION + 1:P_REGION + 5]
    free = np.mean([contact(params, x_lo + u * (x_hi - x_lo), y_lo + v * (y_hi - y_lo)) == FREE for u, v in grid])
    if free < MIN_FREE_SHARE:
        raise UserError(f"env.start_region: the car fits (clear of walls and outside the target) in {free:.1%} of "
                        f"the region; it needs at least {MIN_FREE_SHARE:.0%}")


@njit(cache=True)
def reset(params, state, rng):
    """The map's start pose, or with ``start_region`` a pose drawn from the agent's stream.

    The pose is uniform over the region (x, y, heading), redrawn while the car
    would touch a wall or the target; after ``START_DRAWS`` draws without a free
    pose (a region that is almost all wall) the map's own start is used.
    """
    state[0] = params[P_START_X]
    state[1] = params[P_START_Y]
    state[2] = params[P_START_H]
    if params[P_REGION] == 0.0:
        return
    r = P_REGION + 1
    for _ in range(START_DRAWS):
        x = params[r] + uniform(rng) * (params[r + 1] - params[r])
        y = params[r + 2] + uniform(rng) * (params[r + 3] - params[r + 2])
        h = params[r + 4] + uniform(rng) * (params[r + 5] - params[r + 4])
        if contact(params, x, y) == FREE:
            state[0], state[1], state[2] = x, y, h
            return


@njit(cache=True)
def blocked(params, px, py):
    """Whether point (px, py) is inside a wall or outside the arena (the definition a ray samples)."""
    if px < 0.0 or py < 0.0 or px >= params[P_ARENA_W] or py >= params[P_ARENA_H]:
        return True
    for i in range(int(params[P_N_WALLS])):
        k = P_WALLS + 4 * i
        if params[k] <= px < params[k] + params[k + 2] and params[k + 1] <= py < params[k + 1] + params[k + 3]:
            return True
    return False


@njit(cache=True)
def _segment_meets_rect(x0, y0, dx, dy, reach, rx, ry, rw, rh):
    """Whether the segment (x0, y0) + t·(dx, dy), t ∈ [0, reach], meets the rectangle (slab test).

    Used only to skip walls a ray cannot touch; the rectangle is padded by
    1e-6 px so that no sample inside it is ever skipped.
    """
    pad = 1e-6
    t_low, t_high = 0.0, reach
    for origin, direction, lo, hi in ((x0, dx, rx - pad, rx + rw + pad), (y0, dy, ry - pad, ry + rh + pad)):
        if abs(direction) < 1e-12:
            if origin < lo or origin > hi:
                return False
        else:
            t1, t2 = (lo - origin) / direction, (hi - origin) / direction
            if t1 > t2:
                t1, t2 = t2, t1
            t_low, t_high = max(t_low, t1), min(t_high, t2)
            if t_low > t_high:
                return False
    return True


@njit(cache=True)
def ray_distance(params, x, y, angle_deg):
    """Distance of the first sample (every ``ray_step`` px) inside a wall or outside the arena, else the range."""
    theta = math.radians(angle_deg)
    dx, dy = -math.sin(theta), -math.cos(theta)
    step, reach = params[P_STEP], params[P_RANGE]
    n_walls = int(params[P_N_WALLS])
    # The walls the ray's segment meets, as bits of one integer (at most MAX_WALLS = 32): no array to
    # allocate on every ray of every step.
    candidates = 0
    for i in range(n_walls):
        k = P_WALLS + 4 * i
        if _segment_meets_rect(x, y, dx, dy, reach, params[k], params[k + 1], params[k + 2], params[k + 3]):
            candidates |= 1 << i
    width, height = params[P_ARENA_W], params[P_ARENA_H]
    n = int(reach / step + 1e-9)
    for j in range(1, n + 1):
        d = j * step
        px, py = x + d * dx, y + d * dy
        if px < 0.0 or py < 0.0 or px >= width or py >= height:
            return d
        for c in range(n_walls):
            if (candidates >> c) & 1:
                k = P_WALLS + 4 * c
                if params[k] <= px < params[k] + params[k + 2] and params[k + 1] <= py < params[k + 1] + params[k + 3]:
                    return d
    return reach


@njit(cache=True)
def observe(params, state, obs):
    """Rays, distance and angle to the target point (see the module docstring)."""
    x, y, h = state[0], state[1], state[2]
    n = int(params[P_N_RAYS])
    for i in range(n):
        obs[i] = ray_distance(params, x, y, h + params[P_RAYS + i])
    dx, dy = x - params[P_POINT_X], y - params[P_POINT_Y]
    obs[n] = math.sqrt(dx * dx + dy * dy)
    obs[n + 1] = math.degrees(math.atan2(dx, dy))
    for j in range(n + 2):  # observed as float32, like every Gymnasium Box observation here
        obs[j] = np.float64(np.float32(obs[j]))


@njit(cache=True)
def _overlaps(ax, ay, aw, ah, bx, by, bw, bh):
    return ax < bx + bw and bx < ax + aw and ay < by + bh and by < ay + ah


@njit(cache=True)
def step(params, state, action):
    """Turn (left/right), move, then check arrival and collision; return ``(reward, terminated)``."""
    if action == 1:
        state[2] += params[P_TURN]
    elif action == 2:
        state[2] -= params[P_TURN]
    theta = math.radians(state[2])
    state[0] += params[P_SPEED] * -math.sin(theta)
    state[1] += params[P_SPEED] * -math.cos(theta)
    touched = contact(params, state[0], state[1])
    if touched == TARGET:
        return params[P_R_TARGET], True
    if touched == WALL:
        return params[P_R_WALL], True
    return params[P_R_MOVE], False


FREE, TARGET, WALL = 0, 1, 2


@njit(cache=True)
def contact(params, x, y):
    """What the car centred at (x, y) touches: ``TARGET`` (checked first), ``WALL`` (or the arena's edge), ``FREE``."""
    w, h = params[P_CAR_W], params[P_CAR_H]
    cx, cy = x - w / 2, y - h / 2
    if _overlaps(cx, cy, w, h, params[P_TARGET_X], params[P_TARGET_Y], params[P_TARGET_W], params[P_TARGET_H]):
        return TARGET
    if cx < 0.0 or cy < 0.0 or cx + w > params[P_ARENA_W] or cy + h > params[P_ARENA_H]:
        return WALL
    for i in range(int(params[P_N_WALLS])):
        k = P_WALLS + 4 * i
        if _overlaps(cx, cy, w, h, params[k], params[k + 1], params[k + 2], params[k + 3]):
            return WALL
    return FREE


@njit(cache=True)
def arrived(params, state):
    """Whether the car's rectangle overlaps the target zone."""
    w, h = params[P_CAR_W], params[P_CAR_H]
    return _overlaps(state[0] - w / 2, state[1] - h / 2, w, h, params[P_TARGET_X], params[P_TARGET_Y],
                     params[P_TARGET_W], params[P_TARGET_H])


@njit(cache=True)
def stats_update(params, state, terminated, stats):
    if terminated and arrived(params, state):
        stats[0] = 1.0


# ----------------------------------------------------------------- engine part
# The contract every compiled environment fulfils (see ``tdlab.envs.compiled``):
# ``kernel_reset`` draws a start state and writes its observation,
# ``kernel_step`` advances one step and writes the next observation, and
# ``kernel_stats_reset`` / ``kernel_stats_update`` keep the per-episode statistics
# named in ``STATS``.  The engine's kernel for a study calls these directly.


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
    stats[0] = 0.0


@njit(cache=True)
def kernel_stats_update(params, state, terminated, stats):
    stats_update(params, state, terminated, stats)


class CollisionAvoidanceEnv(RenderedEnv, gym.Env):
    """``tdlab/CollisionAvoidance-v0``: the thesis robot on a map file.

    Keyword arguments: ``map`` (a path to a YAML/JSON map; default the thesis
    arena), ``rays`` (angles relative to the heading, degrees), ``ray_range``,
    ``ray_step``, ``speed``, ``turn``, ``reward_move``, ``reward_target``,
    ``reward_wall``, ``start_region`` (``{x: [lo, hi], y: [lo, hi], heading:
    [lo, hi]}``: a random start pose per episode; default the map's fixed
    start).  Steps with the same kernel the compiled engine runs.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 30}

    def __init__(self, render_mode: str | None = None, **kwargs):
        self.map = load_arena(kwargs.pop("map", None))
        self.params = make_params(self.map, **kwargs)
        n = int(self.params[P_N_RAYS])
        diagonal = math.hypot(self.map.width, self.map.height)
        low = np.array([0.0] * n + [0.0, -180.0], dtype=np.float32)
        high = np.array([self.params[P_RANGE]] * n + [diagonal, 180.0], dtype=np.float32)
        self.observation_space = gym.spaces.Box(low, high, dtype=np.float32)
        self.action_space = gym.spaces.Discrete(N_ACTIONS)
        self.set_render_mode(render_mode)
        self.state = np.zeros(STATE_DIM)
        self._obs = np.zeros(n + 2)

    def _observation(self):
        observe(self.params, self.state, self._obs)
        return self._obs.astype(np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        # A random start (start_region) draws from a stream seeded by the env's own np_random.
        stream = self.np_random.integers(1, 2**63, size=4, dtype=np.uint64)
        reset(self.params, self.state, stream)
        if self.render_mode == "human":
            self.render()
        return self._observation(), {}

    def step(self, action):
        assert self.action_space.contains(action), f"{action!r} ({type(action)}) invalid"
        reward, terminated = step(self.params, self.state, int(action))
        if self.render_mode == "human":
            self.render()
        return self._observation(), float(reward), bool(terminated), False, {"success": bool(
            terminated and arrived(self.params, self.state))}

    def make_renderer(self):
        from tdlab.envs.robot_rendering import RobotRenderer

        return RobotRenderer(self.map, self.params, self.render_mode, self.metadata["render_fps"])
