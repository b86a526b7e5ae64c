"""Eligibility traces z for the learner parts (S&B chapter 12), with one exact sparse scheme.

Every trace rule does, per step, with the learner's gradient ∇q(S, A) = x(S, A)::

    z ← z + ∇q(S, A)          (accumulating; §12.7's box: z_i ← z_i + 1 for i ∈ F(S, A))
    z_i ← 1 for i ∈ F(S, A)   (replacing, binary features only: tables and tiles)
    w ← w + α δ z
    z ← decay · z             (decay = γλ; Watkins's Q(λ) uses 0 after an exploratory action)

**Listed traces** (tables and tiles, where ``x`` is binary and sparse): z is
a flat array over the weights (index ``a · width + i``) and every index whose
trace became non-zero in the episode is kept, once, in a list.  The step only
walks the list.  Its arithmetic equals the full-table one entry by entry:
an entry not in the list has z = 0 exactly, where the full table computes
``w + (αδ)·0 = w`` and ``0 · decay = 0``; an entry in the list gets the very
operations ``w += (αδ)·z``, ``z *= decay`` of the full table.  (The one
difference a full table could show is ``−0.0 + 0.0 = +0.0`` in a weight that
is exactly −0.0; weights start at +0.0 or from q_init, and a sum that rounds
to zero is +0.0.)  ``tests/test_traces.py`` holds the list against a plain
full-table numpy loop.  Entries that decayed to 0 stay listed until the
episode ends (or Watkins's cut), so nothing is listed twice.

**Dense traces** (dense features): z has the shape of w and the step walks
all of it, as the book's algorithm does; only accumulating traces are
defined (``replacing`` would need binary features; the schema refuses it).

**Dutch traces** (true online SARSA(λ), §12.8), with x = x(S, A)::

    z ← γλ z + (1 − α γλ zᵀx) x

(``dutch_listed``/``dutch_dense``: zᵀx with the z before the step, then the
decay, then the addition); the rule then steps ``w`` with
``trace_update(…, decay=1)`` and the learner's own ``update``.

The state of a trace is ``Z = (z, listed, order, count)``; dense traces leave
``listed`` and ``order`` empty, so every learner part has the same tuple shape.  It is scratch: traces
are zero at the start of every episode, and the kernel allocates them once per
call (a chunk of whole episodes).
"""

from __future__ import annotations

import numpy as np
from numba import njit


def new_listed(n_weights, used):
    """Listed traces over ``n_weights`` weights (zero-size when the rule keeps no traces)."""
    n = n_weights if used else 0
    return (np.zeros(n), np.zeros(n, dtype=np.uint8), np.zeros(n, dtype=np.int64), np.zeros(1, dtype=np.int64))


@njit(cache=True)
def clear_listed(Z):
    """z ← 0 (the start of an episode, or Watkins's cut): only the listed entries are non-zero."""
    z, listed, order, count = Z
    for k in range(count[0]):
        i = order[k]
        z[i] = 0.0
        listed[i] = 0
    count[0] = 0


@njit(cache=True)
def visit_listed(Z, i, replacing):
    """z_i ← 1 (replacing) or z_i ← z_i + 1 (accumulating) for the flat weight index ``i``."""
    z, listed, order, count = Z
    if listed[i] == 0:
        listed[i] = 1
        order[count[0]] = i
        count[0] += 1
    z[i] = 1.0 if replacing else z[i] + 1.0


@njit(cache=True)
def step_listed(w, Z, alpha, delta, decay):
    """``w ← w + α δ z`` then ``z ← decay · z`` over the listed entries (w flat as ``a · width + i``)."""
    z, listed, order, count = Z
    width = w.shape[1]
    step = alpha * delta
    for k in range(count[0]):
        i = order[k]
        a = i // width
        j = i - a * width
        w[a, j] += step * z[i]
        z[i] *= decay
    if decay == 0.0:
        clear_listed(Z)


@njit(cache=True)
def step_listed_scaled(w, Z, alpha, delta, decay, scale):
    """:func:`step_listed` with a step size per feature ``α_j = α · scale[j]``."""
    z, listed, order, count = Z
    width = w.shape[1]
    step = alpha * delta
    for k in range(count[0]):
        i = order[k]
        a = i // width
        j = i - a * width
        w[a, j] += step * scale[j] * z[i]
        z[i] *= decay
    if decay == 0.0:
        clear_listed(Z)


@njit(cache=True)
def dutch_listed(Z, width, a, idx, alpha, decay):
    """``z ← decay z + (1 − α decay zᵀx) x`` for the binary x with the active indices ``idx`` of action ``a``.

    An index listed twice is an x_i of 2: it counts twice in zᵀx and receives the addition twice.
    """
    z, listed, order, count = Z
    base = a * width
    dot = 0.0
    for k in range(idx.shape[0]):
        if idx[k] >= 0:
            dot += z[base + idx[k]]
    for k in range(count[0]):
        z[order[k]] *= decay
    add = 1.0 - alpha * decay * dot
    for k in range(idx.shape[0]):
        if idx[k] >= 0:
            i = base + idx[k]
            if listed[i] == 0:
                listed[i] = 1
                order[count[0]] = i
                count[0] += 1
            z[i] += add


def new_dense(w, used):
    """Dense traces shaped like w (zero-size when the rule keeps no traces), in the listed tuple's shape."""
    n = w.shape[0] * w.shape[1] if used else 0
    return (np.zeros(n), np.zeros(0, dtype=np.uint8), np.zeros(0, dtype=np.int64), np.zeros(1, dtype=np.int64))


@njit(cache=True)
def clear_dense(Z):
    z = Z[0]
    for i in range(z.shape[0]):
        z[i] = 0.0


@njit(cache=True)
def visit_dense(Z, w, a, x):
    """Accumulating: ``z_a ← z_a + x(S)`` (∇q(S, A) of the linear learner)."""
    z = Z[0]
    width = w.shape[1]
    for j in range(width):
        z[a * width + j] += x[j]


@njit(cache=True)
def step_dense(w, Z, alpha, delta, decay):
    """``w ← w + α δ z`` then ``z ← decay · z`` over every weight."""
    z = Z[0]
    width = w.shape[1]
    step = alpha * delta
    for a in range(w.shape[0]):
        for j in range(width):
            i = a * width + j
            w[a, j] += step * z[i]
            z[i] *= decay


@njit(cache=True)
def step_dense_scaled(w, Z, alpha, delta, decay, scale):
    """:func:`step_dense` with ``α_j = α · scale[j]``."""
    z = Z[0]
    width = w.shape[1]
    step = alpha * delta
    for a in range(w.shape[0]):
        for j in range(width):
            i = a * width + j
            w[a, j] += step * scale[j] * z[i]
            z[i] *= decay


@njit(cache=True)
def dutch_dense(Z, w, a, x, alpha, decay):
    """``z ← decay z + (1 − α decay zᵀx) x`` with x = x(S) in action ``a``'s block."""
    z = Z[0]
    width = w.shape[1]
    dot = 0.0
    for j in range(width):
        dot += z[a * width + j] * x[j]
    for i in range(z.shape[0]):
        z[i] *= decay
    add = 1.0 - alpha * decay * dot
    for j in range(width):
        z[a * width + j] += add * x[j]
