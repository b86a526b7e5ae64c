"""Double Q-learning as an engine part (role "rule", see :mod:`tdlab.engine.parts`); S&B §6.7, van Hasselt (2010).

Two estimates, Q1 (the learner's ``w``) and Q2 (the rule's array ``R[0]``,
the agent's ``w2``), of the same shape and on the same features.  Each
training step draws u ~ U[0, 1) from the agent's acting stream and updates one
of them with the other evaluating its greedy action (u < ½: Q1)::

    A* = argmax_a Q1(S′, a)                      (ties broken at random, the behaviour's greedy)
    δ  = R + γ Q2(S′, A*) − Q1(S, A)             (no γ-term if S′ is terminal; then no A* is drawn)
    Q1 ← Q1 + α δ ∇Q1(S, A)                      (tabular: Q1(S, A) += α δ)

and the same with 1 and 2 swapped.  The behaviour is ε-greedy on
``q = Q1 + Q2`` (the sum, as the book's box), and so is everything that acts
greedily: the test phase, ``load_agent``, ``export`` and the runtime read
``K/w = Q1 + Q2`` from ``learned.npz`` (``K/w1``, ``K/w2`` are the estimates).
A′ is chosen after the update, from the updated sum.  With tabular learners
both estimates start at ``q_init`` (so the sum at 2 q_init; a uniform
``q_init`` draws Q1 then Q2).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from tdlab.streams import uniform
from tdlab.learners.one_step import episode_start  # noqa: F401  (nothing to reset)
from tdlab.learners.td import greedy, td_error

#: A′ is chosen after the update (from the updated sum), as in Q-learning.
CHOOSES_NEXT_FIRST = False

#: No eligibility traces.
USES_TRACES = False


def rule_scratch(n_actions):
    """Row 0: Q_this(S′, ·) for the argmax; row 1: Q2(s, ·) while summing."""
    return np.zeros((2, n_actions))


@njit(cache=True, inline="always")
def rule_values(values, w, R, S, phi, L, q):
    """``q(s, a) = Q1(s, a) + Q2(s, a)``, the behaviour's values."""
    q2 = S[1]
    values(w, phi, L, q)
    values(R[0], phi, L, q2)
    for b in range(q.shape[0]):
        q[b] = q[b] + q2[b]


@njit(cache=True, inline="always")
def learn(value, values, update, trace_visit, trace_update, trace_dutch, w, R, S, Z, L, a, phi, phi_next, q,
          q_next, a_next, reward, gamma, ends, alpha, epsilon, rng):
    """One estimate (u < ½: Q1) ← α [R + γ Q_other(S′, argmax_a Q_this(S′, a)) − Q_this(S, A)]; return δ."""
    w2 = R[0]
    first = uniform(rng) < 0.5
    this = w if first else w2
    other = w2 if first else w
    v_next = 0.0
    if not ends:
        q_this = S[0]
        values(this, phi_next, L, q_this)
        v_next = value(other, greedy(q_this, rng), phi_next, L)
    delta = td_error(reward, gamma, value(this, a, phi, L), v_next, ends)
    if abs(delta) < np.inf:
        update(this, a, phi, alpha, delta, L)
        q_next[a] = value(w, a, phi_next, L) + value(w2, a, phi_next, L)  # only Q_this(·, A) moved
    return delta
