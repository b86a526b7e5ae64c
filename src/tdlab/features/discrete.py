"""A discrete observation as one table index: ``Discrete``, a ``Tuple`` of ``Discrete``, or ``MultiDiscrete``.

The tabular learner needs one state index per observation.  A ``Discrete(n,
start)`` observation ``o`` is the index ``o − start``.  A ``Tuple`` of
``Discrete`` spaces (Blackjack's ``(player sum, dealer card, usable ace)``) and
a ``MultiDiscrete(nvec, start)`` observation are flattened row-major, the last
component varying fastest — ``numpy.ravel_multi_index`` of the components
minus their starts — so ``n_states = ∏ n_i``.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from numba import njit


class DiscreteIndex:
    """Maps an observation of a discrete space to its row-major table index."""

    def __init__(self, sizes: list[int], starts: list[int], tuple_observation: bool):
        self.sizes = [int(n) for n in sizes]
        self.starts = [int(s) for s in starts]
        self.tuple_observation = tuple_observation  # a Tuple/MultiDiscrete observation (else a scalar)
        self.strides = [math.prod(self.sizes[i + 1:]) for i in range(len(self.sizes))]

    @property
    def n_states(self) -> int:
        return math.prod(self.sizes)

    def __call__(self, observation) -> int:
        parts = np.asarray(observation).reshape(-1) if self.tuple_observation else [observation]
        if len(parts) != len(self.sizes):
            raise ValueError(f"observation {observation!r} has {len(parts)} components, the space {len(self.sizes)}")
        index = 0
        for value, size, start, stride in zip(parts, self.sizes, self.starts, self.strides):
            component = int(value) - start
            if not 0 <= component < size:
                raise ValueError(f"observation {observation!r} is outside its space")
            index += component * stride
        return index


def discrete_index(space: gym.Space) -> DiscreteIndex | None:
    """The index map of a discrete observation space, or None for any other space."""
    if isinstance(space, gym.spaces.Discrete):
        return DiscreteIndex([space.n], [space.start], tuple_observation=False)
    if isinstance(space, gym.spaces.MultiDiscrete):
        return DiscreteIndex(np.asarray(space.nvec).reshape(-1).tolist(),
                             np.asarray(space.start).reshape(-1).tolist(), tuple_observation=True)
    if isinstance(space, gym.spaces.Tuple) and space.spaces and all(
            isinstance(s, gym.spaces.Discrete) for s in space.spaces):
        return DiscreteIndex([s.n for s in space.spaces], [s.start for s in space.spaces], tuple_observation=True)
    return None


# Engine part (role "encoder", see tdlab.engine.parts): ``encode(s, F, x, learning)`` returns phi, the
# learner's input: the observation, which is the table index; ``F`` is the agent's tuple ``()``.


@njit(cache=True)
def encode(s, F, x, learning):
    return int(s[0])


#: The learner's input is the table index phi; ``x`` is a one-element dummy.
WRITES_X = False


def make_input(w, F, obs_dim):
    return np.zeros(1)
