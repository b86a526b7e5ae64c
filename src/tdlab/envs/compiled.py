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

This table is light (the standard library and :mod:`tdlab.envs.shapes`): a
kernel module, with numpy and numba, is imported when its functions or its
parameter vector are first asked for, so that the command line can size a
run, and refuse one that cannot fit, before any of it loads.  Each entry's
observation length, actions and statistics are the kernel module's own
``OBS_DIM``, ``N_ACTIONS`` and ``STATS`` (``tests/test_cli_startup.py``
checks that they agree).
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import import_module
from typing import TYPE_CHECKING, Callable

from tdlab.envs import shapes

if TYPE_CHECKING:
    import numpy as np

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
    #: The name of the kernel module's function that makes the parameter vector from the keywords.
    make_params: str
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
            return getattr(self.functions, self.make_params)(**kwargs)
        except (TypeError, ValueError, OverflowError) as exc:  # a value of the wrong type that a check missed
            if isinstance(exc, UserError):
                raise
            from tdlab.excerpt import shorten

            raise UserError(f"env: {env_id} cannot be made with {', '.join(kwargs) or 'its defaults'} "
                            f"({shorten(str(exc), 100)})") from None


_CARTPOLE = dict(
    kind=CARTPOLE,
    module="tdlab.envs.cartpole",
    obs_dim=4,
    n_actions=2,
    make_params="make_params",
    kwargs=("sutton_barto_reward",),
)
_MOUNTAIN_CAR = dict(kind=MOUNTAIN_CAR, module="tdlab.envs.mountain_car", obs_dim=2, n_actions=3,
                     stats=("success", "max_position"))

COMPILED_ENVS: dict[str, CompiledEnv] = {
    "CartPole-v0": CompiledEnv(default_max_episode_steps=200, **_CARTPOLE),
    "CartPole-v1": CompiledEnv(default_max_episode_steps=500, **_CARTPOLE),
    "tdlab/Chain-v0": CompiledEnv(
        kind=CHAIN, module="tdlab.envs.chain", obs_dim=1, n_actions=2, default_max_episode_steps=100,
        make_params="make_params", kwargs=("n_states", "goal_reward", "step_reward"),
        n_discrete=shapes.chain_states, stats=("success",),
    ),
    "MountainCar-v0": CompiledEnv(
        default_max_episode_steps=200, make_params="make_v0_params",
        kwargs=("goal_velocity", "reward", "potential_scale", "potential_gamma", "terminate_at_goal"), **_MOUNTAIN_CAR,
    ),
    "tdlab/MountainCarHills-v0": CompiledEnv(
        default_max_episode_steps=500, make_params="make_hills_params",
        kwargs=("terrain", "min_position", "max_position", "max_speed", "goal_position", "goal_velocity", "reward",
                "potential_scale", "potential_gamma", "terminate_at_goal"),
        **_MOUNTAIN_CAR,
    ),
    "tdlab/CollisionAvoidance-v0": CompiledEnv(
        kind=ROBOT, module="tdlab.envs.robot", obs_dim=shapes.robot_obs_dim({}), n_actions=3, default_max_episode_steps=1000,
        make_params="make_params",
        kwargs=("map", "rays", "ray_range", "ray_step", "speed", "turn", "reward_move", "reward_target",
                "reward_wall", "start_region"),
        stats=("success",), obs_dim_of=shapes.robot_obs_dim, step_cost_of=shapes.robot_samples_per_step,
    ),
    "CliffWalking-v1": CompiledEnv(
        kind=CLIFF_WALKING, module="tdlab.envs.cliff_walking", obs_dim=1, n_actions=4,
        default_max_episode_steps=None,  # Gymnasium registers no cap
        make_params="make_params", kwargs=("is_slippery",),
        n_discrete=shapes.cliff_walking_states, stats=(),
    ),
    "tdlab/MaximizationBias-v0": CompiledEnv(
        # n_actions: the least there is; action_count() gives max(2, n_actions_b) from the keywords.
        kind=MAXIMIZATION_BIAS, module="tdlab.envs.maximization_bias", obs_dim=1, n_actions=2, default_max_episode_steps=100,
        make_params="make_params", kwargs=("n_actions_b", "b_mean", "b_std"),
        n_discrete=shapes.maximization_bias_states, stats=("left_from_a",),
        n_actions_of=shapes.maximization_bias_actions,
    ),
}

