"""The tabular value function as an engine part (role "learner", see :mod:`tdlab.engine.parts`).

q(s, a) = Q(s, a), stored action-major as ``w[a, s]``; the input phi is the
table index s.  The update is ``Q(S, A) ← Q(S, A) + α δ`` (S&B eq. 6.8 with the
rule's δ).  ``update_by_visits`` takes α = 1 / N(S, A)^ω from the agent's
visit counts instead of the schedule's α (``learner.alpha: {kind: visits}``);
its ``L`` is ``(N, ω)``.

Traces (rules with λ, see :mod:`tdlab.learners.traces`): listed traces over
the table, ``z(S, A) ← z(S, A) + 1`` (accumulating) or ``← 1`` (replacing),
``Q ← Q + α δ z`` and ``z ← decay · z`` over the pairs visited in the episode.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from tdlab.learners import traces
from tdlab.learners.td import tabular_update, visit_step_size


@njit(cache=True, forceinline=True)  # every step: in the kernel's loop, not a call (see tdlab.streams)
def values(w, phi, L, q):
    for a in range(w.shape[0]):
        q[a] = w[a, phi]


@njit(cache=True)
def value(w, a, phi, L):
    return w[a, phi]


@njit(cache=True)
def update(w, a, phi, alpha, delta, L):
    tabular_update(w, a, phi, alpha, delta)


@njit(cache=True)
def update_by_visits(w, a, phi, alpha, delta, L):
    visits, power = L
    tabular_update(w, a, phi, visit_step_size(visits, a, phi, power), delta)


def trace_new(w, used):
    return traces.new_listed(w.shape[0] * w.shape[1], used)


@njit(cache=True)
def trace_clear(Z):
    traces.clear_listed(Z)


@njit(cache=True)
def trace_visit(Z, w, a, phi, replacing):
    traces.visit_listed(Z, a * w.shape[1] + phi, replacing)


@njit(cache=True)
def trace_update(w, Z, alpha, delta, decay, L):
    traces.step_listed(w, Z, alpha, delta, decay)


@njit(cache=True)
def trace_dutch(Z, w, a, phi, alpha, decay):
    traces.dutch_listed(Z, w.shape[1], a, np.full(1, phi), alpha, decay)
