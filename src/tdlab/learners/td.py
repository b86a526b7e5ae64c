"""The temporal-difference updates, written once for both engines.

Notation of Sutton & Barto (2018): the TD error of a transition
``(S, A, R, S')`` is ``δ = R + γ·v' − q(S, A)`` where the bootstrap value ``v'``
is ``max_a q(S', a)`` for Q-learning and ``q(S', A')`` for SARSA.  A terminal
transition (the MDP ended) does not bootstrap: ``δ = R − q(S, A)``.  A time-limit
truncation is not terminal, so it bootstraps as usual.

Linear value function: ``q(s, a) = x(s)ᵀ w_a`` and the semi-gradient step
``w_a ← w_a + α δ x(s)`` (S&B eq. 10.2 with ``∇q = x``).  Tabular: the same step
with a one-hot ``x``, i.e. ``Q(s, a) ← Q(s, a) + α δ``.

These functions are compiled with numba; the python path calls them directly,
so both engines apply the same arithmetic.
"""

from __future__ import annotations

from numba import njit

from tdlab.streams import integer, uniform

@njit(cache=True)
def td_error(reward, gamma, q_sa, v_next, terminated):
    """δ = R + γ v' − q(S, A), without the γ v' term on a terminal transition."""
    if terminated:
        return reward - q_sa
    return reward + gamma * v_next - q_sa


#: The dot product may be re-associated (vectorised); NaN and inf stay visible,
#: so divergence is still detected.  Both engines call the same function.
DOT_FASTMATH = {"reassoc", "nsz", "contract"}


@njit(cache=True, fastmath=DOT_FASTMATH)
def linear_value(w, a, x):
    """``q(s, a) = x(s)ᵀ w[a]`` (vectorised sum; the same code in both engines)."""
    total = 0.0
    for i in range(x.shape[0]):
        total += w[a, i] * x[i]
    return total


@njit(cache=True)
def linear_q(w, x, q):
    """Write ``q[a] = x ᵀ w[a]`` for every action ``a``."""
    for a in range(w.shape[0]):
        q[a] = linear_value(w, a, x)


@njit(cache=True)
def linear_update(w, action, x, alpha, delta):
    """Semi-gradient step ``w[action] += α δ x``."""
    step = alpha * delta
    for i in range(x.shape[0]):
        w[action, i] += step * x[i]


@njit(cache=True)
def scaled_linear_update(w, action, x, alpha, delta, alpha_scale):
    """Semi-gradient step with a step size per feature: ``w[action, i] += α_i δ x_i``, ``α_i = α · alpha_scale[i]``.

    Konidaris et al.'s Fourier basis scales ``α_i = α / ‖c_i‖`` so high frequencies move less.
    """
    step = alpha * delta
    for i in range(x.shape[0]):
        w[action, i] += step * alpha_scale[i] * x[i]


@njit(cache=True)
def tabular_q(w, state_index, q):
    """Write ``q[a] = Q(s, a)``; the table is stored action-major as ``w[a, s]``."""
    for a in range(w.shape[0]):
        q[a] = w[a, state_index]


@njit(cache=True)
def tabular_update(w, action, state_index, alpha, delta):
    """``Q(s, a) += α δ``."""
    w[action, state_index] += alpha * delta


@njit(cache=True)
def visit_step_size(visits, action, state_index, power):
    """Count the visit of (s, a) and return its step size ``α = 1 / N(s, a)^ω``.

    With ω = 1 the estimate is the sample mean of its targets; any ω in
    (0.5, 1] meets the stochastic-approximation conditions Σ α = ∞,
    Σ α² < ∞ (S&B eq. 2.7) for every state-action pair visited infinitely often.
    """
    n = visits[action, state_index] + 1.0
    visits[action, state_index] = n
    return n ** -power


# The action choices below run every step of the kernel: ``forceinline`` (LLVM's ``alwaysinline``, no
# compile-time cost, see :mod:`tdlab.streams`) puts them in the kernel's loop instead of calls.
@njit(cache=True, forceinline=True)
def greedy_first(q):
    """The greedy action of a trained agent: ``argmax_a q(a)``, the lowest index among equal values.

    This is the one rule by which a trained agent chooses wherever it is
    evaluated or deployed: the test phase, ``load_agent(...).act``,
    ``tdlab render``, ``tdlab export`` and the standard-library runtime.  It
    needs no random stream, so the same agent makes the same choice on a robot,
    in a video and in the test phase.  (It is the runtime's loop: a strictly
    larger value replaces the best so far.)
    """
    best = q[0]
    best_a = 0
    for a in range(1, q.shape[0]):
        v = q[a]
        better = v > best
        best_a = a if better else best_a
        best = v if better else best
    return best_a


@njit(cache=True, forceinline=True)
def greedy(q, rng):
    """An action of largest ``q``; ties are broken uniformly at random (the behaviour policy's greedy step).

    Training breaks ties at random so that equal estimates (a fresh table, or
    Q₀ = 0 everywhere) do not all push the agent the same way.

    One pass with selects instead of branches (the comparison of action values
    is unpredictable, and a mispredicted branch costs more than the rest of the
    choice); the random tie-break runs only when there is a tie.
    """
    best = q[0]
    best_a = 0
    n_best = 1
    for a in range(1, q.shape[0]):
        v = q[a]
        better = v > best
        n_best = 1 if better else (n_best + 1 if v == best else n_best)
        best_a = a if better else best_a
        best = v if better else best
    if n_best == 1:
        return best_a
    pick = integer(rng, n_best)
    for a in range(q.shape[0]):
        if q[a] == best:
            if pick == 0:
                return a
            pick -= 1
    return best_a


@njit(cache=True, forceinline=True)
def epsilon_greedy(q, epsilon, rng):
    """With probability ε a uniformly random action, otherwise :func:`greedy`."""
    if epsilon > 0.0 and uniform(rng) < epsilon:
        return integer(rng, q.shape[0])
    return greedy(q, rng)


@njit(cache=True, forceinline=True)
def choose(q, epsilon, training, rng):
    """The action an agent takes: ε-greedy while training, :func:`greedy_first` when evaluated."""
    if training:
        return epsilon_greedy(q, epsilon, rng)
    return greedy_first(q)
