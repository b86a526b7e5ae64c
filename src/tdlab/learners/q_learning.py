"""Q-learning as an engine part (role "rule", see :mod:`tdlab.engine.parts`); S&B §6.5.

Off-policy TD control: δ = R + γ max_a q(S′, a) − q(S, A).  The next action is
chosen after the update, from the updated values.
"""

from __future__ import annotations

from numba import njit

from tdlab.learners.one_step import apply, episode_start, rule_scratch, rule_values  # noqa: F401  (the one-step rule's parts)
from tdlab.learners.td import td_error

#: Q-learning bootstraps on the greedy value, so A′ is chosen after the update.
CHOOSES_NEXT_FIRST = False


@njit(cache=True)
def bootstrap(q_next, a_next, epsilon):
    """``max_a q(S′, a)``: a plain max with selects; a NaN propagates, so divergence shows."""
    best = q_next[0]
    for a in range(1, q_next.shape[0]):
        v = q_next[a]
        best = v if (v > best or v != v) else best
    return best


#: A one-step rule keeps no eligibility traces.
USES_TRACES = False


@njit(cache=True, inline="always")
def learn(value, values, update, trace_visit, trace_update, trace_dutch, w, R, S, Z, L, a, phi, phi_next, q,
          q_next, a_next, reward, gamma, ends, alpha, epsilon, rng):
    """δ = R + γ max_a q(S′, a) − q(S, A); w ← w + α δ ∇q(S, A); return δ (not finite: nothing is updated)."""
    delta = td_error(reward, gamma, q[a], bootstrap(q_next, a_next, epsilon), ends)
    apply(value, update, w, L, a, phi, phi_next, q_next, alpha, delta)
    return delta
