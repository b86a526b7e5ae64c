"""Expected SARSA as an engine part (role "rule", see :mod:`tdlab.engine.parts`); S&B §6.6.

δ = R + γ Σ_a π(a | S′) q(S′, a) − q(S, A), with π the ε-greedy behaviour
policy the agent follows: every action has probability ε/|A|, and the greedy
actions share the remaining 1 − ε equally (tdlab's ε-greedy breaks ties
uniformly at random, so with n tied maxima each gets (1 − ε)/n more).  The
expectation removes the variance that SARSA's sampled A′ adds; with ε = 0 it
is Q-learning's max.  The next action is chosen after the update.
"""

from __future__ import annotations

from numba import njit

from tdlab.learners.one_step import apply, episode_start, rule_scratch, rule_values  # noqa: F401  (the one-step rule's parts)
from tdlab.learners.td import td_error

#: Expected SARSA bootstraps on an expectation, not on the next action: A′ is chosen after the update.
CHOOSES_NEXT_FIRST = False


@njit(cache=True)
def bootstrap(q_next, a_next, epsilon):
    """``Σ_a π(a | S′) q(S′, a)`` under ε-greedy; a NaN propagates, so divergence shows."""
    n_actions = q_next.shape[0]
    best = q_next[0]
    total = 0.0
    for a in range(n_actions):
        v = q_next[a]
        total += v
        best = v if (v > best or v != v) else best
    n_best = 0
    greedy_total = 0.0
    for a in range(n_actions):
        if q_next[a] == best:
            n_best += 1
            greedy_total += q_next[a]
    if n_best == 0:  # best is NaN
        return best
    return epsilon * total / n_actions + (1.0 - epsilon) * greedy_total / n_best


#: A one-step rule keeps no eligibility traces.
USES_TRACES = False


@njit(cache=True, inline="always")
def learn(value, values, update, trace_visit, trace_update, trace_dutch, w, R, S, Z, L, a, phi, phi_next, q,
          q_next, a_next, reward, gamma, ends, alpha, epsilon, rng):
    """δ = R + γ Σ_a π(a | S′) q(S′, a) − q(S, A); w ← w + α δ ∇q(S, A); return δ (not finite: nothing is updated)."""
    delta = td_error(reward, gamma, q[a], bootstrap(q_next, a_next, epsilon), ends)
    apply(value, update, w, L, a, phi, phi_next, q_next, alpha, delta)
    return delta
