"""The compiled population loop equals a plain transcription of S&B's algorithms (§6.4–6.6).

The reference below steps one agent in Python, calling the same kernel pieces
(CartPole step, features, ε-greedy with the agent's stream) in the order of
Sutton & Barto's boxes.  The compiled engine must end with the same weights
and the same episode returns.  Episodes are short (cap 12) so truncations
happen often; a variant that bootstraps on terminal transitions, or not on
truncations, ends elsewhere, which shows the test can tell the difference.
"""

import numpy as np
import pytest

from tdlab.api import prepare
from tdlab.engine import simulate
from tdlab.streams import kernel_state
from tdlab.envs import cartpole
from tdlab.exploration.schedules import encode, epsilon_at
from tdlab.features.random_units import ACTIVATION_CODE, compute
from tdlab.learners import td

from conftest import tiny_linear_study


def reference(agent, study, bootstrap_terminal=False, bootstrap_truncation=True):
    """One agent, step by step, as in S&B §6.4 (SARSA) and §6.5 (Q-learning)."""
    w = np.zeros_like(agent.w)
    rng = kernel_state(study.seed, agent.seed_index)
    WT = np.ascontiguousarray(agent.unit_W.T)
    act = ACTIVATION_CODE[study.features.activation]
    kind, params = encode(study.exploration.epsilon, study.episodes)
    sarsa = study.learner.rule == "sarsa"
    expected = study.learner.rule == "expected_sarsa"
    alpha, gamma = study.learner.alpha, study.learner.gamma
    cap = study.env.max_episode_steps
    p = cartpole.make_params()

    def x_of(obs):
        x = np.zeros(w.shape[1])
        compute(obs, WT, agent.unit_b, act, x)
        return x

    def q_of(x):
        return np.array([td.linear_value(w, a, x) for a in range(w.shape[0])])

    returns = []
    for e in range(study.episodes):
        eps = epsilon_at(kind, params, e)
        state, obs = np.zeros(8), np.zeros(4)
        cartpole.reset(p, state, rng)
        cartpole.observe(state, obs)
        x = x_of(obs)
        a = td.epsilon_greedy(q_of(x), eps, rng)
        G, t = 0.0, 0
        while True:
            r, terminal = cartpole.step(p, state, a)
            cartpole.observe(state, obs)
            t += 1
            G += r
            truncated = not terminal and t >= cap
            x2 = x_of(obs)
            q2 = q_of(x2)
            a2 = td.epsilon_greedy(q2, eps, rng) if sarsa and not terminal else 0
            if expected:  # S&B §6.6: Σ_a π(a|S') q(S', a), π ε-greedy with ties sharing the greedy mass
                greedy = q2 == q2.max()
                v_next = eps * q2.sum() / q2.size + (1.0 - eps) * q2[greedy].sum() / greedy.sum()
            else:
                v_next = q2[a2] if sarsa else q2.max()
            ends = (terminal and not bootstrap_terminal) or (truncated and not bootstrap_truncation)
            delta = (r if ends else r + gamma * v_next) - td.linear_value(w, a, x)
            td.linear_update(w, a, x, alpha, delta)
            if terminal or truncated:
                break
            x = x2
            if not sarsa:
                a2 = td.epsilon_greedy(q_of(x), eps, rng)
            a = a2
        returns.append(G)
    return w, np.array(returns)


@pytest.mark.parametrize("rule", ["q_learning", "sarsa", "expected_sarsa"])
def test_compiled_engine_equals_the_reference_loop(rule):
    raw = tiny_linear_study(episodes=40, seeds=3, test_episodes=0, grid={},
                            env={"id": "CartPole-v1", "max_episode_steps": 12})
    raw["learner"]["rule"] = rule
    raw["exploration"] = {"epsilon": 0.3}  # frequent falls as well as truncations
    prepared = prepare(raw)
    log = simulate(prepared.agents, prepared.compiled)
    sensitive_terminal, sensitive_truncation, all_returns = [], [], []
    for agent in prepared.agents:
        w_ref, returns_ref = reference(agent, agent.study)
        assert np.allclose(agent.w, w_ref, rtol=1e-10, atol=1e-12)
        assert np.array_equal(log.returns[agent.index, :40], returns_ref)
        all_returns.append(returns_ref)
        # The reference is sensitive to both rules about the end of an episode.
        w_wrong_terminal, _ = reference(agent, agent.study, bootstrap_terminal=True)
        w_wrong_truncation, _ = reference(agent, agent.study, bootstrap_truncation=False)
        sensitive_terminal.append(not np.allclose(agent.w, w_wrong_terminal, rtol=1e-6))
        sensitive_truncation.append(not np.allclose(agent.w, w_wrong_truncation, rtol=1e-6))
    # Truncations (return 12) and terminations both occurred, and the reference
    # is sensitive to both rules about the end of an episode.
    all_returns = np.concatenate(all_returns)
    assert (all_returns == 12).any() and (all_returns < 12).any()
    assert any(sensitive_terminal) and any(sensitive_truncation)
