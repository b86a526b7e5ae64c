"""Mountain Car for the tests' plain reference loops, stepped as one engine steps it.

``python_path``: Gymnasium's own ``MountainCar-v0``, seeded as the python path
seeds it (the agent's env seed on the first reset only); otherwise tdlab's
kernel, drawing every start from the agent's stream ``rng``, as the compiled
engine does.  Either way ``step`` reports a truncation at the study's step cap.
"""

from __future__ import annotations

import numpy as np

from tdlab.engine.python_runner import make_env
from tdlab.streams import env_seed
from tdlab.envs import mountain_car


class ReferenceCar:
    def __init__(self, study, seed_index: int, rng, python_path: bool):
        self.python_path, self.rng, self.cap = python_path, rng, study.env.max_episode_steps
        self.env = make_env(study) if python_path else None
        self.seed = env_seed(study.seed, seed_index)
        self.params, self.state, self.obs, self.t = mountain_car.make_v0_params(), np.zeros(8), np.zeros(2), 0

    def reset(self) -> np.ndarray:
        self.t = 0
        if self.python_path:
            obs, _ = self.env.reset(seed=self.seed)
            self.seed = None
            return obs
        mountain_car.reset(self.params, self.state, self.rng)
        mountain_car.observe(self.state, self.obs)
        return self.obs.copy()

    def step(self, a: int) -> tuple[np.ndarray, float, bool, bool]:
        """``(obs, reward, terminated, truncated)``."""
        self.t += 1
        if self.python_path:
            obs, r, terminal, truncated, _ = self.env.step(a)
        else:
            r, terminal = mountain_car.step(self.params, self.state, a)
            mountain_car.observe(self.state, self.obs)
            obs, truncated = self.obs.copy(), False
        return obs, r, terminal, truncated or (not terminal and self.t >= self.cap)

    def close(self) -> None:
        if self.env is not None:
            self.env.close()
