"""Observation scaling before a dense feature map (``features.normalize``).

Every scaling is one affine map per dimension, ``s̃_j = (s_j − m_j) / h_j``,
optionally clipped to [−1, 1]:

* ``bounds``: ``m_j = (low_j + high_j) / 2`` and ``h_j = (high_j − low_j) / 2``,
  so ``[low_j, high_j]`` maps onto [−1, 1]; values outside are clipped.
* ``standardize``: ``m_j`` and ``h_j`` are the mean and (population) standard
  deviation of ``samples`` draws of the observation space, uniform over its
  bounds and rounded to its dtype as ``Box.sample`` does: scikit-learn's
  ``StandardScaler().fit([observation_space.sample() for _ in range(n)])``,
  drawn from the agent's own initialisation stream.  Not clipped.

Why: the features of a linear value function see the observation's scale.
MountainCar's velocity (±0.07) hardly moves a random unit while its position
(−1.2 … 0.6) moves them all; scaled, both matter.
"""

from __future__ import annotations

import numpy as np
from numba import njit

NONE = 0  # the raw observation
AFFINE = 1  # (s − m) / h
CLIPPED = 2  # (s − m) / h, clipped to [−1, 1]

KIND_CODE = {"none": NONE, "standardize": AFFINE, "bounds": CLIPPED}


@njit(cache=True)
def apply(kind, obs, shift, scale, out):
    """Write ``out_j = (obs_j − shift_j) / scale_j`` (clipped to [−1, 1] for ``CLIPPED``)."""
    if kind == CLIPPED:
        clipped(obs, (shift, scale), out)
    else:
        affine(obs, (shift, scale), out)


# Engine parts (role "scale", see tdlab.engine.parts): ``scale_obs(obs, N, S)`` returns the scaled
# observation s, written into the scratch array ``S``; ``N`` is the agent's ``(m, h)``.
# Inlined at numba IR level, like every part that returns an array: the kernel runs without reference
# counting and numba compiles a callee with its caller's choice (and caches it by signature alone), so a
# compiled call shared by the kernel and a counting caller would free or leak the array it returns.


@njit(cache=True, inline="always")
def raw(obs, N, S):
    """No scaling: the features read the observation itself."""
    return obs


@njit(cache=True, inline="always")
def affine(obs, N, S):
    """``s_j = (obs_j − m_j) / h_j`` (``standardize``: m = μ, h = σ)."""
    shift, scale = N
    for j in range(obs.shape[0]):
        S[j] = (obs[j] - shift[j]) / scale[j]
    return S


@njit(cache=True, inline="always")
def clipped(obs, N, S):
    """``s_j = clip((obs_j − m_j) / h_j, −1, 1)`` (``bounds``: m the centre, h the half-width)."""
    shift, scale = N
    for j in range(obs.shape[0]):
        v = (obs[j] - shift[j]) / scale[j]
        S[j] = min(max(v, -1.0), 1.0)
    return S


def bounds_map(low, high) -> tuple[np.ndarray, np.ndarray]:
    """``(m, h)``: the centre and half-width of ``[low, high]`` in each dimension."""
    low, high = np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
    return (low + high) / 2.0, (high - low) / 2.0


def draw_samples(rng: np.random.Generator, low, high, n: int, dtype=np.float32) -> np.ndarray:
    """``n`` draws uniform over ``[low, high]``, rounded to ``dtype``: ``n`` calls of ``Box.sample()``.

    One call of ``uniform`` with ``size=(n, D)`` consumes the generator exactly as
    ``n`` calls with ``size=(D,)`` (row-major), so the draws equal Gymnasium's.
    """
    low, high = np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
    samples = rng.uniform(low=low, high=high, size=(n, low.shape[0]))
    return samples.astype(dtype).astype(np.float64)


def standardize_map(samples: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(μ, σ)`` of ``samples`` as ``StandardScaler`` computes them (a zero σ becomes 1)."""
    mean = samples.mean(axis=0)
    std = samples.std(axis=0)
    return mean, np.where(std == 0.0, 1.0, std)
