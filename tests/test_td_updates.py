"""The TD updates match their equations (S&B notation)."""

import numpy as np
import pytest

from tdlab.streams import kernel_state
from tdlab.learners import q_learning, sarsa, td


def test_td_error_bootstraps_unless_terminal():
    assert td.td_error(1.0, 0.9, 2.0, 5.0, False) == pytest.approx(1.0 + 0.9 * 5.0 - 2.0)
    assert td.td_error(1.0, 0.9, 2.0, 5.0, True) == pytest.approx(1.0 - 2.0)


def test_linear_update_is_the_semi_gradient_step():
    rng = np.random.default_rng(0)
    w = rng.normal(size=(3, 50))
    x = rng.normal(size=50)
    before = w.copy()
    td.linear_update(w, 1, x, 0.01, -2.5)
    expected = before.copy()
    expected[1] += 0.01 * -2.5 * x
    assert np.allclose(w, expected, rtol=0, atol=1e-15)
    assert np.array_equal(w[[0, 2]], before[[0, 2]])


def test_linear_q_is_x_transpose_w():
    rng = np.random.default_rng(1)
    w, x = rng.normal(size=(2, 400)), rng.normal(size=400)
    q = np.zeros(2)
    td.linear_q(w, x, q)
    assert np.allclose(q, w @ x, rtol=1e-13)


def test_tabular_update_on_hand_made_transitions():
    Q = np.zeros((2, 3))  # stored action-major: Q[a, s]
    alpha, gamma = 0.5, 0.9
    Q[0, 1], Q[1, 1] = 2.0, 4.0
    # (s=0, a=1, r=1, s'=1) non-terminal: δ = 1 + 0.9·max(2, 4) − 0
    delta = td.td_error(1.0, gamma, Q[1, 0], q_learning.bootstrap(Q[:, 1].copy(), 0, 0.0), False)
    td.tabular_update(Q, 1, 0, alpha, delta)
    assert Q[1, 0] == pytest.approx(0.5 * (1 + 0.9 * 4.0))
    # SARSA bootstraps on the action taken next, not the max.
    delta = td.td_error(1.0, gamma, Q[0, 2], sarsa.bootstrap(Q[:, 1].copy(), 0, 0.0), False)
    assert delta == pytest.approx(1 + 0.9 * 2.0)
    # Terminal: no bootstrap.
    delta = td.td_error(-1.0, gamma, Q[1, 0], 123.0, True)
    td.tabular_update(Q, 1, 0, alpha, delta)
    assert Q[1, 0] == pytest.approx(0.5 * (1 + 3.6) + 0.5 * (-1 - 0.5 * (1 + 3.6)))


def test_greedy_breaks_ties_uniformly_and_otherwise_takes_the_max():
    rng = kernel_state(1, 0)
    picks = [td.greedy(np.array([1.0, 3.0, 3.0, 0.0]), rng) for _ in range(4000)]
    counts = np.bincount(picks, minlength=4)
    assert counts[0] == counts[3] == 0
    assert abs(counts[1] - counts[2]) < 300
    assert all(td.greedy(np.array([0.0, 5.0, 1.0]), rng) == 1 for _ in range(100))


def test_epsilon_greedy_explores_at_rate_epsilon():
    rng = kernel_state(2, 0)
    q = np.array([0.0, 1.0, 0.0, 0.0])
    picks = np.array([td.epsilon_greedy(q, 0.4, rng) for _ in range(20000)])
    # greedy with prob 1 − ε + ε/4, each other action ε/4
    assert np.mean(picks == 1) == pytest.approx(0.6 + 0.1, abs=0.015)
    assert np.mean(picks == 3) == pytest.approx(0.1, abs=0.01)
    assert all(td.epsilon_greedy(q, 0.0, rng) == 1 for _ in range(200))
