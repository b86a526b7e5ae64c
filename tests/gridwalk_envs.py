"""A user's own environment, registered on import: what ``env.import`` is for (used by the tests).

``tdlabtest/GridWalk-v0``: a 3 × 4 grid observed as ``MultiDiscrete([3, 4], start=[1, 1])``
(row, column, both counted from 1); the agent starts in (1, 1) and gets +1 on
reaching (3, 4), −0.01 per other step.  Actions: 0 down, 1 right, 2 up, 3 left.
"""

import gymnasium as gym
import numpy as np

IMPORTED = []  # the tests check that importing happened once per process


class GridWalk(gym.Env):
    def __init__(self, rows: int = 3, cols: int = 4):
        self.rows, self.cols = rows, cols
        self.observation_space = gym.spaces.MultiDiscrete([rows, cols], start=[1, 1])
        self.action_space = gym.spaces.Discrete(4)
        self.position = np.array([1, 1])

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.position = np.array([1, 1])
        return self.position.copy(), {}

    def step(self, action):
        move = {0: (1, 0), 1: (0, 1), 2: (-1, 0), 3: (0, -1)}[int(action)]
        self.position = np.clip(self.position + move, [1, 1], [self.rows, self.cols])
        done = bool(self.position[0] == self.rows and self.position[1] == self.cols)
        return self.position.copy(), (1.0 if done else -0.01), done, False, {}


if "tdlabtest/GridWalk-v0" not in gym.envs.registry:
    gym.register("tdlabtest/GridWalk-v0", entry_point=GridWalk, max_episode_steps=50)
IMPORTED.append(True)


class Coin(gym.Env):
    """``tdlabtest/Coin-v0``: one state, one action, one step; episode k pays ``REWARDS[k % 7]``."""

    REWARDS = (1.0, -2.0, 0.5, 3.0, -1.0, 2.5, 0.0)

    def __init__(self):
        self.observation_space = gym.spaces.Discrete(1)
        self.action_space = gym.spaces.Discrete(1)
        self.episode = -1

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.episode += 1
        return 0, {}

    def step(self, action):
        return 0, self.REWARDS[self.episode % len(self.REWARDS)], True, False, {}


if "tdlabtest/Coin-v0" not in gym.envs.registry:
    gym.register("tdlabtest/Coin-v0", entry_point=Coin, max_episode_steps=10)
