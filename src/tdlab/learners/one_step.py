"""What the one-step rules (Q-learning, SARSA, expected SARSA) share as engine parts (role "rule").

A rule part (see :mod:`tdlab.engine.parts`) gives the loop the behaviour's
values ``rule_values(values, w, R, S, phi, L, q)``, its scratch
``rule_scratch(n_actions)``, ``episode_start(trace_clear, S, Z)`` and ``learn(...)``, the whole update of one
transition, written with the learner part's functions that the assembled
module passes in.  A one-step rule keeps no arrays of its own (``R = ()``), no
scratch and no traces: q is the learner's q, and the update is the learner's
semi-gradient step ``w ← w + α δ ∇q(S, A)`` with the rule's δ, after which
only q(S′, A) is recomputed (only w_A moved).  The arithmetic is the one the
generic kernel had (golden digests).
"""

from __future__ import annotations

import numpy as np
from numba import njit


def rule_scratch(n_actions):
    """No scratch."""
    return np.zeros((0, n_actions))


@njit(cache=True, inline="always")
def episode_start(trace_clear, S, Z):
    """Nothing to reset: a one-step rule keeps no traces."""


@njit(cache=True, inline="always")
def rule_values(values, w, R, S, phi, L, q):
    """The behaviour's ``q(s, ·)``: the learner's."""
    values(w, phi, L, q)


@njit(cache=True, inline="always")
def apply(value, update, w, L, a, phi, phi_next, q_next, alpha, delta):
    """``w_A ← w_A + α δ ∇q(S, A)`` and ``q(S′, A)`` refreshed, unless δ is not finite (the agent diverged)."""
    if abs(delta) < np.inf:
        update(w, a, phi, alpha, delta, L)
        q_next[a] = value(w, a, phi_next, L)  # only w_A moved
