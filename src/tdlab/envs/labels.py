"""Names and units of observation dimensions and actions, for figures and exported policies."""

from __future__ import annotations

from importlib import import_module

OBSERVATION_LABELS: dict[str, list[str]] = {
    "CartPole": ["cart position x (m)", "cart velocity ẋ (m/s)", "pole angle θ (rad)", "pole angular velocity θ̇ (rad/s)"],
    "MountainCar": ["position (m)", "velocity (m/step)"],
}


#: Each environment module names its own actions (``ACTION_NAMES``); the module of each family, imported
#: when its names are asked for (the kernels' modules import numba, which a figure without actions never needs).
ACTION_MODULES: dict[str, str] = {
    "CartPole": "tdlab.envs.cartpole",
    "MountainCar": "tdlab.envs.mountain_car",
    "MountainCarHills": "tdlab.envs.mountain_car",
    "Chain": "tdlab.envs.chain",
    "CollisionAvoidance": "tdlab.envs.robot",
    "CliffWalking": "tdlab.envs.cliff_walking",
}


def action_names(env_id: str, n_actions: int) -> list[str]:
    """Names of an environment's actions (``action a`` where unknown)."""
    module = ACTION_MODULES.get(_family(env_id))
    names = None if module is None else list(import_module(module).ACTION_NAMES)
    if names is None or len(names) != n_actions:
        return [f"action {a}" for a in range(n_actions)]
    return names


def _family(env_id: str) -> str:
    return env_id.split("/")[-1].split("-")[0]


def observation_labels(env_id: str, n_dims: int) -> list[str]:
    """Axis labels of an environment's observation (``obs[j]`` where unknown)."""
    family = _family(env_id)
    if family == "CollisionAvoidance" and n_dims >= 3:
        return [f"ray {i + 1} (px)" for i in range(n_dims - 2)] + ["distance to target (px)", "angle to target (°)"]
    labels = OBSERVATION_LABELS.get(family) or OBSERVATION_LABELS.get(family.replace("Hills", ""))
    if labels is None or len(labels) != n_dims:
        return [f"obs[{j}]" for j in range(n_dims)]
    return labels
