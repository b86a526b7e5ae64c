"""Random-unit features ("MLP-like" random Fourier features) for linear Q-learning.

``x(s)`` concatenates G groups of U units.  Group k has weights
``W_k = sqrt(2 γ_k) · N(0, 1)`` (U × D) and offsets ``b_k ~ Uniform(0, 2π)`` (U),
and unit i of group k is ``f(W_k[i] · s + b_k[i])``.  With ``f = cos`` one group is
scikit-learn's ``RBFSampler(gamma=γ_k)`` without its constant factor
``sqrt(2 / U)``: the factor is left out so that the SGD step size ``α`` has the
same meaning as in the study (‖x‖² ≈ G·U/2 for cos units).  The option
``rbf_sampler_scale`` puts it back (:func:`rbf_sampler_factor`), so a study
written against scikit-learn's ``RBFSampler`` runs with its own learning rate.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from tdlab.features.vector_cos import vector_cos
from tdlab.runtime import ACTIVATIONS  # the one list, shared with the study schema and the device runtime

ACTIVATION_CODE = {name: code for code, name in enumerate(ACTIVATIONS)}


def draw_units(rng: np.random.Generator, scales, units_per_scale: int, obs_dim: int):
    """Draw ``(W, b)`` for all groups: W is (G·U, D), b is (G·U,)."""
    weights, offsets = [], []
    for scale in scales:
        weights.append(np.sqrt(2.0 * scale) * rng.standard_normal((units_per_scale, obs_dim)))
        offsets.append(rng.uniform(0.0, 2.0 * np.pi, size=units_per_scale))
    return np.concatenate(weights), np.concatenate(offsets)


def rbf_sampler_factor(units_per_scale: int) -> float:
    """``sqrt(2) / sqrt(U)``, the factor of ``RBFSampler.transform``, computed as scikit-learn does."""
    return float(np.sqrt(2.0) / np.sqrt(units_per_scale))


@njit(cache=True)
def scale_in_place(x, factor):
    """``x ← factor · x`` (the ``rbf_sampler_scale`` option)."""
    for i in range(x.shape[0]):
        x[i] *= factor


@njit(cache=True)
def compute(obs, WT, b, activation, x):
    """Write ``x = f(W obs + b)`` in place; ``WT`` is ``W`` transposed (D × units), C-contiguous.

    The transposed layout lets the compiler vectorise over units; the sum over
    observation dimensions runs in index order, ``((b + W₀s₀) + W₁s₁) + …``,
    rounded after every operation.  Up to four dimensions are added in one
    pass over the units (the same operations in the same order as one pass per
    dimension, but ``x`` is loaded and stored once instead of four times).
    ``activation`` is an ``ACTIVATION_CODE``.
    """
    obs_dim, n_units = WT.shape
    j = 0
    if obs_dim >= 4:
        s0, s1, s2, s3 = obs[0], obs[1], obs[2], obs[3]
        for i in range(n_units):
            x[i] = (((b[i] + WT[0, i] * s0) + WT[1, i] * s1) + WT[2, i] * s2) + WT[3, i] * s3
        j = 4
    elif obs_dim >= 2:
        s0, s1 = obs[0], obs[1]
        for i in range(n_units):
            x[i] = (b[i] + WT[0, i] * s0) + WT[1, i] * s1
        j = 2
    else:
        for i in range(n_units):
            x[i] = b[i]
    while j + 4 <= obs_dim:
        s0, s1, s2, s3 = obs[j], obs[j + 1], obs[j + 2], obs[j + 3]
        for i in range(n_units):
            x[i] = (((x[i] + WT[j, i] * s0) + WT[j + 1, i] * s1) + WT[j + 2, i] * s2) + WT[j + 3, i] * s3
        j += 4
    while j < obs_dim:
        s_j = obs[j]
        for i in range(n_units):
            x[i] += WT[j, i] * s_j
        j += 1
    if activation == 0:
        for i in range(n_units):
            x[i] = vector_cos(x[i])
    elif activation == 1:
        for i in range(n_units):
            x[i] = 1.0 / (1.0 + np.exp(-x[i]))
    else:
        # tanh z = 1 − 2 / (e^{2z} + 1): ~2.7× faster than libm's tanh in this loop,
        # absolute error ≲ 2e-16, and exact ±1 in the tails (e^{2z} → 0 or inf).
        for i in range(n_units):
            x[i] = 1.0 - 2.0 / (np.exp(2.0 * x[i]) + 1.0)


# Engine part (role "encoder", see tdlab.engine.parts): ``encode(s, F, x, learning)`` returns phi, the
# learner's input: ``x`` = the random units of s; ``F`` is the agent's tuple ``(Wᵀ, b, activation code, output factor)``.


# Inlined at numba IR level, as every part that returns an array: the kernel runs without reference
# counting and numba compiles a callee with its caller's choice (and caches it by signature alone), so a
# compiled call shared by the kernel and a counting caller would free or leak the array it returns.
@njit(cache=True, inline="always")
def encode(s, F, x, learning):
    WT, b, activation, factor = F
    compute(s, WT, b, activation, x)
    if factor != 1.0:
        scale_in_place(x, factor)
    return x


#: The learner's input is ``x`` itself (the loop swaps the buffers of S and S′).
WRITES_X = True


def make_input(w, F, obs_dim):
    """x(s): one entry per weight of an action."""
    return np.zeros(w.shape[1])
