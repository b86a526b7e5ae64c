"""tdlab's environments, registered with Gymnasium when tdlab is imported (or, if Gymnasium is not
loaded yet, right after its first import: ``import tdlab`` stays cheap).

Each module holds one environment: its parameters, the numba kernels the
engine compiles (``reset``, ``step``, ``observe``) and the ``gymnasium.Env``
class that wraps the same kernels.
"""

from __future__ import annotations

from tdlab._on_import import when_imported

#: Gymnasium id → (entry point, default step cap).
TDLAB_ENVS = {
    "tdlab/Chain-v0": ("tdlab.envs.chain:ChainEnv", 100),
    "tdlab/MountainCarHills-v0": ("tdlab.envs.mountain_car:MountainCarHillsEnv", 500),
    "tdlab/CollisionAvoidance-v0": ("tdlab.envs.robot:CollisionAvoidanceEnv", 1000),
    "tdlab/MaximizationBias-v0": ("tdlab.envs.maximization_bias:MaximizationBiasEnv", 100),
}


def register_envs(gym=None) -> None:
    """Register tdlab's environments with Gymnasium (idempotent); ``gym`` is the gymnasium module."""
    if gym is None:
        import gymnasium as gym
    for env_id, (entry_point, cap) in TDLAB_ENVS.items():
        if env_id not in gym.envs.registry:
            gym.register(id=env_id, entry_point=entry_point, max_episode_steps=cap)


def require_registered(env_id: str) -> None:
    """Refuse an ``env.id`` that Gymnasium does not know (tdlab's own are registered on its import).

    The message passes on Gymnasium's own hint, from the check ``gymnasium.make``
    would make (``Taxi-v3``: "Please use `Taxi-v4` instead"; ``cartpole-v1``:
    "Did you mean: `CartPole`?"; ``MountainCar-v1``: the versions there are).
    """
    import gymnasium as gym

    from tdlab.errors import UserError

    if env_id not in gym.envs.registry:
        raise UserError(f"env.id: unknown environment {env_id!r} (not registered with Gymnasium"
                        f"{_gymnasium_hint(gym, env_id)})")


def _gymnasium_hint(gym, env_id: str) -> str:
    """``": <Gymnasium's words>"`` for an id it does not have, or ``""`` when it has nothing to add.

    ``gymnasium.spec`` only reads the registry (an id's ``module:`` prefix is not
    imported there).  An id without a version that names a registered
    environment is one Gymnasium would complete itself: tdlab asks for the
    version, and names the newest.
    """
    try:
        gym.spec(env_id)
    except gym.error.Error as exc:
        said = " ".join(str(exc).split())
    else:
        return ""
    if said.startswith("No registered env with id"):  # Gymnasium's generic words: the name exists, unversioned
        from gymnasium.envs.registration import find_highest_version, get_env_id, parse_env_id

        try:
            namespace, name, _ = parse_env_id(env_id)
            newest = find_highest_version(namespace, name)
        except gym.error.Error:
            return ""
        return f": give its version, e.g. {get_env_id(namespace, name, newest)}" if newest is not None else ""
    return f": {said}"


when_imported("gymnasium", register_envs)
