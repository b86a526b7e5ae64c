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
    """Refuse an ``env.id`` that Gymnasium does not know (tdlab's own are registered on its import)."""
    import gymnasium as gym

    from tdlab.errors import UserError

    if env_id not in gym.envs.registry:
        raise UserError(f"env.id: unknown environment {env_id!r} (not registered with Gymnasium)")


when_imported("gymnasium", register_envs)
