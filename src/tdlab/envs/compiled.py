"""The environments that have a compiled kernel: the engine parts registered under Gymnasium ids.

Each kernel module (``cartpole``, …) is one engine part: numba functions over
a float64 state vector and a float64 parameter vector, with the contract

- ``kernel_reset(params, state, obs, rng)``: draw a start state from the
  agent's stream ``rng`` and write its observation into ``obs``;
- ``kernel_step(params, state, action, obs) -> (reward, terminated)``: one step,
  writing the next observation;
- ``kernel_stats_reset(params, state, stats)`` and
  ``kernel_stats_update(params, state, terminated, stats)``: the per-episode
  statistics named in the module's ``STATS`` (none for CartPole);

and ``make_params(**kwargs)`` in Python, from Gymnasium's keyword arguments.
:data:`COMPILED_ENVS` maps Gymnasium ids onto the modules; the engine assembles
each study's kernel from the module it names (:mod:`tdlab.engine.assemble`),
so adding an environment means one module and one entry here.  An id not
listed here runs on the python path through Gymnasium itself.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import import_module
from typing import Callable

import numpy as np

from tdlab.envs import cartpole, chain, cliff_walking, maximization_bias, mountain_car, robot

CARTPOLE = 0
CHAIN = 1
MOUNTAIN_CAR = 2
ROBOT = 3
CLIFF_WALKING = 4
MAXIMIZATION_BIAS = 5

#: Largest state vector of any kernel (the engine allocates this much per agent).
MAX_STATE_DIM = 8


@dataclass(frozen=True)
class CompiledEnv:
    """What the engine needs to know about a kernel registered under a Gymnasium id."""

    kind: int
    #: The dotted name of the kernel module (the engine part, see the module docstring).
    module: str
    obs_dim: int
    n_actions: int
    #: None: the environment has no step cap of its own (a study must set ``env.max_episode_steps``).
    default_max_episode_steps: int | None
    make_params: Callable[..., np.ndarray]
    #: Keyword arguments accepted in ``env:`` (those of the Gymnasium class).
    kwargs: tuple[str, ...]
    #: For a Discrete observation space: its size from the keyword arguments.
    n_discrete: Callable[[dict], int] | None = None
    #: Per-episode statistics the kernel records (extra columns of the episodes table).
    stats: tuple[str, ...] = ()
    #: For an observation whose length depends on the keyword arguments (the robot's rays).
    obs_dim_of: Callable[[dict], int] | None = None
    #: For an action count that depends on the keyword arguments (maximization bias: B's actions).
    n_actions_of: Callable[[dict], int] | None = None
    #: Elementary operations of one environment step that the keyword arguments control (the robot's
    #: ray samples), for the run's work estimate; None: a small constant.
    step_cost_of: Callable[[dict], int] | None = None

    @property
    def functions(self):
        """The kernel module itself (its ``kernel_*`` functions)."""
        return import_module(self.module)

    def observation_dim(self, kwargs: dict) -> int:
        return self.obs_dim_of(kwargs) if self.obs_dim_of else self.obs_dim

    def action_count(self, kwargs: dict) -> int:
        return self.n_actions_of(kwargs) if self.n_actions_of else self.n_actions

    def step_cost(self, kwargs: dict) -> int:
        """Operations of one step of the environment (at least 1; see ``step_cost_of``)."""
        return max(1, self.step_cost_of(kwargs)) if self.step_cost_of else 1

    def params(self, env_id: str, kwargs: dict) -> np.ndarray:
        """The kernel's parameter vector; unknown keyword arguments are refused."""
        from tdlab.errors import UserError

        for key in kwargs:
            if key not in self.kwargs:
                accepted = ", ".join(self.kwargs) or "none"
                raise UserError(f"env.{key}: {env_id} takes no keyword '{key}' (accepted: {accepted})")
        try:
            return self.make_params(**kwargs)
        except (TypeError, ValueError, OverflowError) as exc:  # a value of the wrong type that a check missed
            if isinstance(exc, UserError):
                raise
            from tdlab.excerpt import shorten

            raise UserError(f"env: {env_id} cannot be made with {', '.join(kwargs) or 'its defaults'} "
                            f"({shorten(str(exc), 100)})") from None


_CARTPOLE = dict(
    kind=CARTPOLE,
    module="tdlab.envs.cartpole",
    obs_dim=cartpole.OBS_DIM,
    n_actions=cartpole.N_ACTIONS,
    make_params=cartpole.make_params,
    kwargs=("sutton_barto_reward",),
)

COMPILED_ENVS: dict[str, CompiledEnv] = {
    "CartPole-v0": CompiledEnv(default_max_episode_steps=200, **_CARTPOLE),
    "CartPole-v1": CompiledEnv(default_max_episode_steps=500, **_CARTPOLE),
    "tdlab/Chain-v0": CompiledEnv(
        kind=CHAIN, module="tdlab.envs.chain", obs_dim=chain.OBS_DIM, n_actions=chain.N_ACTIONS, default_max_episode_steps=100,
        make_params=chain.make_params, kwargs=("n_states", "goal_reward", "step_reward"),
        n_discrete=chain.n_states_of, stats=chain.STATS,
    ),
    "MountainCar-v0": CompiledEnv(
        kind=MOUNTAIN_CAR, module="tdlab.envs.mountain_car", obs_dim=mountain_car.OBS_DIM, n_actions=mountain_car.N_ACTIONS,
        default_max_episode_steps=200, make_params=mountain_car.make_v0_params,
        kwargs=("goal_velocity", "reward", "potential_scale", "potential_gamma", "terminate_at_goal"), stats=mountain_car.STATS,
    ),
    "tdlab/MountainCarHills-v0": CompiledEnv(
        kind=MOUNTAIN_CAR, module="tdlab.envs.mountain_car", obs_dim=mountain_car.OBS_DIM, n_actions=mountain_car.N_ACTIONS,
        default_max_episode_steps=500, make_params=mountain_car.make_hills_params,
        kwargs=("terrain", "min_position", "max_position", "max_speed", "goal_position", "goal_velocity", "reward",
                "potential_scale", "potential_gamma", "terminate_at_goal"),
        stats=mountain_car.STATS,
    ),
    "tdlab/CollisionAvoidance-v0": CompiledEnv(
        kind=ROBOT, module="tdlab.envs.robot", obs_dim=len(robot.THESIS_RAYS) + 2, n_actions=robot.N_ACTIONS, default_max_episode_steps=1000,
        make_params=robot.make_params,
        kwargs=("map", "rays", "ray_range", "ray_step", "speed", "turn", "reward_move", "reward_target",
                "reward_wall", "start_region"),
        stats=robot.STATS, obs_dim_of=robot.obs_dim_of, step_cost_of=robot.samples_per_step,
    ),
    "CliffWalking-v1": CompiledEnv(
        kind=CLIFF_WALKING, module="tdlab.envs.cliff_walking", obs_dim=cliff_walking.OBS_DIM, n_actions=cliff_walking.N_ACTIONS,
        default_max_episode_steps=None,  # Gymnasium registers no cap
        make_params=cliff_walking.make_params, kwargs=("is_slippery",),
        n_discrete=cliff_walking.n_states_of, stats=cliff_walking.STATS,
    ),
    "tdlab/MaximizationBias-v0": CompiledEnv(
        # n_actions: the least there is; action_count() gives max(2, n_actions_b) from the keywords.
        kind=MAXIMIZATION_BIAS, module="tdlab.envs.maximization_bias", obs_dim=maximization_bias.OBS_DIM, n_actions=2, default_max_episode_steps=100,
        make_params=maximization_bias.make_params, kwargs=("n_actions_b", "b_mean", "b_std"),
        n_discrete=maximization_bias.n_states_of, stats=maximization_bias.STATS,
        n_actions_of=maximization_bias.n_actions_of,
    ),
}

