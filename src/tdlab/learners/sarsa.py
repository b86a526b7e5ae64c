"""SARSA as an engine part (role "rule", see :mod:`tdlab.engine.parts`); S&B §6.4.

On-policy TD control: A′ is drawn ε-greedily from q(S′, ·) before the update,
and δ = R + γ q(S′, A′) − q(S, A); the agent then takes that A′.
"""

from __future__ import annotations

from numba import njit

from tdlab.learners.one_step import apply, episode_start, rule_scratch, rule_values  # noqa: F401  (the one-step rule's parts)
from tdlab.learners.td import td_error

#: SARSA bootstraps on the action it will take, so A′ is chosen before the update.
CHOOSES_NEXT_FIRST = True


@njit(cache=True)
def bootstrap(q_next, a_next, epsilon):
    """``q(S′, A′)``."""
    return q_next[a_next]


#: A one-step rule keeps no eligibility traces.
USES_TRACES = False


@njit(cache=True, inline="always")
def learn(value, values, update, trace_visit, trace_update, trace_dutch, w, R, S, Z, L, a, phi, phi_next, q,
          q_next, a_next, reward, gamma, ends, alpha, epsilon, rng):
    """δ = R + γ q(S′, A′) − q(S, A); w ← w + α δ ∇q(S, A); return δ (not finite: nothing is updated)."""
    delta = td_error(reward, gamma, q[a], bootstrap(q_next, a_next, epsilon), ends)
    apply(value, update, w, L, a, phi, phi_next, q_next, alpha, delta)
    return delta
