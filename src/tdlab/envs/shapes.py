"""How big the compiled environments' observations and action sets are, from their keyword arguments.

These are the few facts about an environment that a run's estimate needs
(:mod:`tdlab.experiment.budget`) and that depend on ``env:`` keywords: a
chain's number of states, the robot's rays, the maximization-bias task's
actions in B.  They live here, with the standard library only, so that
:data:`tdlab.envs.compiled.COMPILED_ENVS` can be read, and a run that cannot
fit refused, without importing numpy, numba or any kernel.  Each kernel
module re-exports its own (``chain.n_states_of`` …).
"""

from __future__ import annotations

#: The robot's rays in the thesis (degrees from its heading): its default ``rays``.
THESIS_RAYS = (-60.0, 0.0, 60.0)
#: A chain's states unless ``n_states`` says otherwise.
CHAIN_STATES = 10
#: Cliff walking's grid, 4 rows × 12 columns: every cell is an observation, as Gymnasium counts them.
CLIFF_WALKING_CELLS = 4 * 12
#: The maximization-bias task's observations: A, B and the terminal state.
MAXIMIZATION_BIAS_STATES = 3
#: Actions in B unless ``n_actions_b`` says otherwise.
MAXIMIZATION_BIAS_ACTIONS_B = 10


def chain_states(kwargs: dict) -> int:
    """Number of observations (table rows) of a chain made with ``kwargs``."""
    return int(kwargs.get("n_states", CHAIN_STATES))


def cliff_walking_states(kwargs: dict) -> int:
    """Number of observations (table rows): every cell of the grid."""
    return CLIFF_WALKING_CELLS


def maximization_bias_actions(kwargs: dict) -> int:
    """Actions of every state of the task made with ``kwargs``: ``max(2, n_actions_b)``."""
    return max(2, int(kwargs.get("n_actions_b", MAXIMIZATION_BIAS_ACTIONS_B)))


def maximization_bias_states(kwargs: dict) -> int:
    """Number of observations (table rows): A, B and the terminal state."""
    return MAXIMIZATION_BIAS_STATES


def robot_obs_dim(kwargs: dict) -> int:
    """The robot's observation length: one value per ray, then distance and angle to the target."""
    return len(kwargs.get("rays", THESIS_RAYS)) + 2


def robot_samples_per_step(kwargs: dict) -> int:
    """Ray samples of one robot step (rays × ``ray_range / ray_step``), for the run's work estimate."""
    rays = kwargs.get("rays", THESIS_RAYS)
    ray_range, ray_step = float(kwargs.get("ray_range", 300.0)), float(kwargs.get("ray_step", 4.0))
    return len(rays) * int(ray_range / ray_step + 1e-9)
