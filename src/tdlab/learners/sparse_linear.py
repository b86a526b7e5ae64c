"""The linear value function over binary features given by their active indices (tile coding).

With tile coding (S&B §9.5.4) the feature vector x(s) is binary with exactly
one 1 per tiling, so ``q(s, a) = w_aᵀ x(s) = Σ_{i active} w[a, i]`` and the
semi-gradient step ``w_a ← w_a + α δ x(s)`` (eq. 10.2, ``∇q = x``) adds α δ
to each active weight: no multiplications, ``tilings`` additions.

tdlab keeps one weight vector per action (``w[a, i]``, like every linear
learner of tdlab) instead of hashing the action into the tiles as the book's
Mountain Car code does (``tiles(iht, 8, floats, [action])``); see
docs/features.md.

An index listed twice adds its weight twice and receives α δ twice: exactly
what the dense x(s) with a 2 in that entry gives, which is what ``tiles3``
plus a plain gradient step computes.  Within one observation each tiling
gives a different coordinate tuple, but once the table is full two tuples can
hash to the same index.  A negative index (−1, "no tile": a lookup that does
not insert, see :mod:`tdlab.features.tiles`) contributes nothing and
receives nothing.

Traces (rules with λ, see :mod:`tdlab.learners.traces`): listed traces over
the weights; for each active tile i of (S, A), ``z[A, i] ← z[A, i] + 1``
(accumulating: a tile listed twice adds 2, as the dense x(s) with a 2 does)
or ``← 1`` (replacing, §12.7's box).

Step size: tdlab uses α as given.  The book writes α per tiling, e.g.
α = 0.1/8 for 8 tilings (Figure 10.2), so that one update moves q(s, a) by
about ``tilings · α · δ = 0.1 δ``; a tdlab study writes ``alpha: 0.0125``.

Sums run over the active indices in tiling order, with plain additions, so
the standard-library runtime reproduces ``value`` bit for bit.
"""

from __future__ import annotations

from numba import njit

from tdlab.learners import traces


@njit(cache=True)
def value(w, a, idx):
    """``q(s, a) = Σ_k w[a, idx[k]]`` over the active indices (negative ones skipped), in order."""
    total = 0.0
    for k in range(idx.shape[0]):
        i = idx[k]
        if i >= 0:
            total += w[a, i]
    return total


@njit(cache=True)
def values(w, idx, q):
    """Write ``q[a] = value(w, a, idx)`` for every action ``a``."""
    for a in range(w.shape[0]):
        q[a] = value(w, a, idx)


@njit(cache=True)
def update(w, a, idx, alpha, delta):
    """Semi-gradient step ``w[a, idx[k]] += α δ`` for each active ``k`` (a repeated index adds each time)."""
    step = alpha * delta
    for k in range(idx.shape[0]):
        i = idx[k]
        if i >= 0:
            w[a, i] += step


# Engine-part forms (role "learner", see tdlab.engine.parts): phi is the int64 array of active tiles and the
# learner has no arrays of its own (L = ()).


@njit(cache=True)
def part_values(w, phi, L, q):
    values(w, phi, q)


@njit(cache=True)
def part_value(w, a, phi, L):
    return value(w, a, phi)


@njit(cache=True)
def part_update(w, a, phi, alpha, delta, L):
    update(w, a, phi, alpha, delta)


def trace_new(w, used):
    return traces.new_listed(w.shape[0] * w.shape[1], used)


@njit(cache=True)
def trace_clear(Z):
    traces.clear_listed(Z)


@njit(cache=True)
def trace_visit(Z, w, a, phi, replacing):
    base = a * w.shape[1]
    for k in range(phi.shape[0]):
        i = phi[k]
        if i >= 0:
            traces.visit_listed(Z, base + i, replacing)


@njit(cache=True)
def trace_update(w, Z, alpha, delta, decay, L):
    traces.step_listed(w, Z, alpha, delta, decay)


@njit(cache=True)
def trace_dutch(Z, w, a, phi, alpha, decay):
    traces.dutch_listed(Z, w.shape[1], a, phi, alpha, decay)
