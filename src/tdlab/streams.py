"""Per-agent random streams (below the engine: the parts — environments, learners — draw from them too).

Every agent owns a random stream derived from ``(root seed, seed index)`` with
NumPy's :class:`~numpy.random.SeedSequence`.  Keying the stream by the *seed
index* (not by the agent's position in the population) means seed ``k`` of a
configuration gives the same result whether it runs alone or inside a sweep,
and different configurations are compared on common random numbers.

Inside compiled code each agent draws from its own xoshiro256** generator
(Blackman & Vigna), whose 256-bit state is a row of a ``uint64`` array, so the
draws never depend on which thread runs the agent.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Child streams of an agent's SeedSequence, by purpose.
STREAM_INIT = 0  # parameter initialisation (random features, random Q0)
STREAM_KERNEL = 1  # draws made while acting (env resets, exploration, ties)
STREAM_ENV_SEED = 2  # the seed handed to a Gymnasium env on the python path
STREAM_EVAL = 3  # draws of the greedy evaluation episodes during training (their start states)
STREAM_EVAL_ENV_SEED = 4  # the seed of the python path's evaluation env


def agent_seed_sequence(root_seed: int, seed_index: int) -> np.random.SeedSequence:
    """The SeedSequence of seed ``seed_index`` of a study with root ``root_seed``."""
    return np.random.SeedSequence(entropy=root_seed, spawn_key=(seed_index,))


def child_sequence(root_seed: int, seed_index: int, stream: int) -> np.random.SeedSequence:
    """One purpose-specific child stream of an agent (see ``STREAM_*``)."""
    parent = agent_seed_sequence(root_seed, seed_index)
    return np.random.SeedSequence(entropy=parent.entropy, spawn_key=parent.spawn_key + (stream,))


def init_generator(root_seed: int, seed_index: int) -> np.random.Generator:
    """NumPy generator for an agent's parameter initialisation."""
    return np.random.Generator(np.random.PCG64(child_sequence(root_seed, seed_index, STREAM_INIT)))


def kernel_state(root_seed: int, seed_index: int, stream: int = STREAM_KERNEL) -> np.ndarray:
    """The 4-word xoshiro256** state of an agent's acting stream, or of ``stream`` (never all zero)."""
    state = child_sequence(root_seed, seed_index, stream).generate_state(4, np.uint64)
    if not state.any():  # pragma: no cover - probability 2**-256
        state[0] = np.uint64(1)
    return state


def env_seed(root_seed: int, seed_index: int, stream: int = STREAM_ENV_SEED) -> int:
    """A 32-bit seed for a Gymnasium environment's first reset (python path)."""
    return int(child_sequence(root_seed, seed_index, stream).generate_state(1, np.uint32)[0])


# The draws the kernel makes every step are marked ``forceinline`` (LLVM's ``alwaysinline``: unlike
# numba's ``inline="always"`` the function is typed and compiled once, so inlining costs no compile
# time).  Left to LLVM's cost model, ``choose`` and its draws stayed calls out of line in the kernel.
@njit(cache=True, forceinline=True)
def _rotl(x, k):
    return (x << np.uint64(k)) | (x >> np.uint64(64 - k))


@njit(cache=True, forceinline=True)
def next_u64(s):
    """Advance the xoshiro256** state ``s`` (uint64[4]) and return 64 random bits."""
    result = _rotl(s[1] * np.uint64(5), 7) * np.uint64(9)
    t = s[1] << np.uint64(17)
    s[2] ^= s[0]
    s[3] ^= s[1]
    s[1] ^= s[2]
    s[0] ^= s[3]
    s[2] ^= t
    s[3] = _rotl(s[3], 45)
    return result


@njit(cache=True, forceinline=True)
def uniform(s):
    """A float64 uniform on [0, 1) with 53 random bits."""
    return float(next_u64(s) >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True, forceinline=True)
def integer(s, n):
    """A uniform integer in ``[0, n)``."""
    k = int(uniform(s) * n)
    return k if k < n else n - 1


@njit(cache=True)
def normal(s):
    """A standard normal draw, by the Box–Muller transform of two uniforms.

    Always exactly two draws from ``s`` (no rejection loop, unlike the polar
    method), so the stream's position after a draw does not depend on its
    values.  ``1 − u₁`` lies in (0, 1], so the logarithm is finite; the second
    normal the transform gives (the sine) is not kept.
    """
    u1 = 1.0 - uniform(s)
    u2 = uniform(s)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


@njit(cache=True)
def splitmix64(x):
    """SplitMix64's output function (Steele, Lea & Flood 2014): a bijective mix of 64 bits."""
    z = x
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


@njit(cache=True)
def counter_uniform(key, counter):
    """Draw ``counter`` (0, 1, 2, …) of the SplitMix64 sequence seeded by ``key``, as a uniform on [0, 1).

    For a kernel whose ``step`` has no random stream of its own: ``reset``
    draws a ``key`` from the agent's stream (53 bits, :func:`draw_key`, so it
    is exact in a float64 state vector) and keeps a step counter beside it;
    draw k of the episode is then SplitMix64's k-th output from seed ``key``,
    ``mix(key + (k + 1)·γ)`` with γ = 0x9E3779B97F4A7C15, a well-tested generator.
    """
    z = np.uint64(key) + (np.uint64(counter) + np.uint64(1)) * np.uint64(0x9E3779B97F4A7C15)
    return float(splitmix64(z) >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True)
def draw_key(s):
    """53 random bits from ``s`` as a whole float64 (exact), the seed of a :func:`counter_uniform` sequence."""
    return float(next_u64(s) >> np.uint64(11))
