"""Names and units of observation dimensions, for axes of figures."""

from __future__ import annotations

OBSERVATION_LABELS: dict[str, list[str]] = {
    "CartPole": ["cart position x (m)", "cart velocity ẋ (m/s)", "pole angle θ (rad)", "pole angular velocity θ̇ (rad/s)"],
    "MountainCar": ["position (m)", "velocity (m/step)"],
}


def observation_labels(env_id: str, n_dims: int) -> list[str]:
    """Axis labels of an environment's observation (``obs[j]`` where unknown)."""
    family = env_id.split("/")[-1].split("-")[0]
    labels = OBSERVATION_LABELS.get(family)
    if labels is None or len(labels) != n_dims:
        return [f"obs[{j}]" for j in range(n_dims)]
    return labels
