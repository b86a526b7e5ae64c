"""True online SARSA(λ) as an engine part (role "rule", see :mod:`tdlab.engine.parts`); S&B §12.8.

van Seijen & Sutton (2014), with the book's box for linear q(s, a) = wᵀx(s, a)
(tdlab's x(s, a) is x(s) in action a's block of w).  A′ is drawn ε-greedily
before the update, then::

    Q  = wᵀx(S, A),  Q′ = wᵀx(S′, A′)       (Q′ = 0 if S′ is terminal)
    δ  = R + γ Q′ − Q
    z  ← γλ z + (1 − α γλ zᵀx) x           (dutch traces, x = x(S, A))
    w  ← w + α (δ + Q − Q_old) z − α (Q − Q_old) x
    Q_old ← Q′

with z = 0 and Q_old = 0 at the start of every episode (Q_old is the rule's
scratch ``S[0, 0]``).  Q is the loop's q(S, A), computed with the current
weights (the step recomputes all of q(S′, ·) after moving w), and Q′ is
q(S′, A′) before the update, as in the box.  For linear learners: dense
features (one α for every feature) and tiles (sparse: the traces are listed,
:mod:`tdlab.learners.traces`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from tdlab.learners.one_step import rule_values  # noqa: F401  (q is the learner's q)
from tdlab.learners.td import td_error

#: A′ is chosen before the update (Q′ = q(S′, A′)).
CHOOSES_NEXT_FIRST = True

#: Dutch traces, kept by the learner part.
USES_TRACES = True


def rule_scratch(n_actions):
    """``S[0, 0]`` is Q_old."""
    return np.zeros((1, n_actions))


@njit(cache=True, inline="always")
def episode_start(trace_clear, S, Z):
    """z ← 0, Q_old ← 0."""
    trace_clear(Z)
    S[0, 0] = 0.0


@njit(cache=True, inline="always")
def learn(value, values, update, trace_visit, trace_update, trace_dutch, w, R, S, Z, L, a, phi, phi_next, q, q_next,
          a_next, reward, gamma, ends, alpha, epsilon, rng):
    """δ = R + γQ′ − Q; dutch z; w ← w + α(δ + Q − Q_old) z − α(Q − Q_old) x; Q_old ← Q′; return δ."""
    lam = R[0]
    Q = q[a]
    Q_next = 0.0 if ends else q_next[a_next]
    delta = td_error(reward, gamma, Q, Q_next, ends)
    if abs(delta) < np.inf:
        correction = Q - S[0, 0]
        trace_dutch(Z, w, a, phi, alpha, gamma * lam)
        trace_update(w, Z, alpha, delta + correction, 1.0, L)
        update(w, a, phi, alpha, -correction, L)
        S[0, 0] = Q_next
        values(w, phi_next, L, q_next)  # every traced weight moved
    return delta
