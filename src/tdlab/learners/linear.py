"""The linear value function as an engine part (role "learner", see :mod:`tdlab.engine.parts`).

q(s, a) = x(s)ᵀ w_a; the input phi is the feature vector x(s).  The update is
the semi-gradient step ``w_A ← w_A + α δ x(S)`` (S&B eq. 10.2 with ∇q = x).
``update_scaled`` gives feature i the step size α_i = α · L[0][i] (Fourier's
α/‖c_i‖).

Traces (rules with λ, see :mod:`tdlab.learners.traces`): dense accumulating
traces ``z_A ← z_A + x(S)``, ``w ← w + α δ z`` (α_i δ z_i scaled),
``z ← decay · z``; replacing traces need binary features and are refused.
"""

from __future__ import annotations

from numba import njit

from tdlab.learners import traces
from tdlab.learners.td import linear_q, linear_update, linear_value, scaled_linear_update


@njit(cache=True)
def values(w, phi, L, q):
    linear_q(w, phi, q)


@njit(cache=True)
def value(w, a, phi, L):
    return linear_value(w, a, phi)


@njit(cache=True)
def update(w, a, phi, alpha, delta, L):
    linear_update(w, a, phi, alpha, delta)


@njit(cache=True)
def update_scaled(w, a, phi, alpha, delta, L):
    scaled_linear_update(w, a, phi, alpha, delta, L[0])


def trace_new(w, used):
    return traces.new_dense(w, used)


@njit(cache=True)
def trace_clear(Z):
    traces.clear_dense(Z)


@njit(cache=True)
def trace_visit(Z, w, a, phi, replacing):
    traces.visit_dense(Z, w, a, phi)


@njit(cache=True)
def trace_update(w, Z, alpha, delta, decay, L):
    traces.step_dense(w, Z, alpha, delta, decay)


@njit(cache=True)
def trace_update_scaled(w, Z, alpha, delta, decay, L):
    traces.step_dense_scaled(w, Z, alpha, delta, decay, L[0])


@njit(cache=True)
def trace_dutch(Z, w, a, phi, alpha, decay):
    traces.dutch_dense(Z, w, a, phi, alpha, decay)
