"""Traces for linear learners: SARSA(λ), Watkins's Q(λ) and true online SARSA(λ) (S&B §12.7, §12.10, §12.8) on
dense features and tiles, both engines against a plain transcription of the boxes, and a hand-worked dutch trace."""

import numpy as np
import pytest

import tdlab
from tdlab.engine import build_agents
from tdlab.engine.assemble import step_module
from tdlab.engine.parts import LEARNERS, RULES, parts_of
from tdlab.engine.python_runner import Featurizer
from tdlab.streams import kernel_state
from tdlab.experiment.study import expand
from tdlab.exploration.schedules import encode, epsilon_at
from tdlab.learners import linear, td

from reference_car import ReferenceCar


def _study(features, rule, lam, traces=None, **changes):
    learner = {"kind": "linear", "rule": rule, "alpha": 0.05, "gamma": 0.99, "lambda": lam}
    if traces is not None:
        learner["traces"] = traces
    return {"name": "linear-traces", "env": {"id": "MountainCar-v0", "max_episode_steps": 60},
            "features": features, "learner": learner, "exploration": {"epsilon": 0.3},
            "episodes": 4, "seeds": 2, **changes}


POLY = {"kind": "polynomial", "order": 2}
TILES = {"kind": "tiles", "tilings": 4, "tiles": 4, "iht_size": 256}


def _q(w, x, tiled):
    if tiled:
        return np.array([sum(w[a, i] for i in x if i >= 0) for a in range(w.shape[0])])
    return np.array([td.linear_value(w, a, x) for a in range(w.shape[0])])


def book_run(agent, study, python_path):
    """One agent, step by step, as the books' boxes; ``x`` from the agent's own featurizer (a fresh IHT)."""
    rule, lam = study.learner.rule, study.learner.lambda_
    replacing = study.learner.traces == "replacing"
    tiled = agent.tile_coding is not None
    featurize = Featurizer(agent)
    w = np.zeros_like(agent.w)
    rng = kernel_state(study.seed, agent.seed_index)
    alpha, gamma = study.learner.alpha, study.learner.gamma
    decay = gamma * lam
    car = ReferenceCar(study, agent.seed_index, rng, python_path)
    kind, eps_params = encode(study.exploration.epsilon, study.episodes)

    def features(obs, insert):
        x = np.zeros(agent.tile_coding.tilings, dtype=np.int64) if tiled else np.zeros(w.shape[1])
        featurize(obs, x, insert)
        return x

    def add(z, a, x, c):  # z_a ← z_a + c x
        if tiled:
            for i in x:
                if i >= 0:
                    z[a, i] += c
        else:
            z[a] += c * x

    lengths = []
    for e in range(study.episodes):
        eps = epsilon_at(kind, eps_params, e)
        z, q_old = np.zeros_like(w), 0.0
        obs = car.reset()
        x = features(obs, True)
        a = td.epsilon_greedy(_q(w, x, tiled), eps, rng)
        t = 0
        while True:
            obs, r, terminal, truncated = car.step(a)
            t += 1
            x2 = features(obs, not terminal)
            q2 = _q(w, x2, tiled)
            a2 = td.epsilon_greedy(q2, eps, rng) if not terminal else 0
            Q = _q(w, x, tiled)[a]
            target = q2.max() if rule == "q_learning" else q2[a2]
            delta = r - Q if terminal else r + gamma * target - Q
            if rule == "true_online_sarsa":
                xs = [i for i in x if i >= 0] if tiled else None
                dot = 0.0
                if tiled:
                    for i in xs:
                        dot += z[a, i]
                else:
                    for j in range(w.shape[1]):
                        dot += z[a, j] * x[j]
                z *= decay
                add(z, a, x, 1.0 - alpha * decay * dot)
                w += (alpha * (delta + (Q - q_old))) * z
                add(w, a, x, alpha * -(Q - q_old))
                q_old = 0.0 if terminal else q2[a2]
            else:
                if replacing:
                    for i in x:
                        if i >= 0:
                            z[a, i] = 1.0
                else:
                    add(z, a, x, 1.0)
                w += (alpha * delta) * z
                if rule == "q_learning" and q2[a2] != q2.max():
                    z[:] = 0.0  # Watkins: cut after an exploratory action
                else:
                    z *= decay
            if terminal or truncated:
                break
            x, a = x2, a2
        lengths.append(t)
    car.close()
    return w, lengths


CASES = [
    (POLY, "sarsa", 0.9, None), (POLY, "q_learning", 0.8, None), (POLY, "true_online_sarsa", 0.9, None),
    (TILES, "sarsa", 0.9, "replacing"), (TILES, "sarsa", 0.7, "accumulating"), (TILES, "q_learning", 0.9, "replacing"),
    (TILES, "true_online_sarsa", 0.9, None),
]


@pytest.mark.parametrize("engine", ["compiled", "python"])
@pytest.mark.parametrize("features,rule,lam,traces", CASES)
def test_both_engines_equal_the_books_boxes_on_linear_features(features, rule, lam, traces, engine):
    raw = _study(features, rule, lam, traces)
    results = tdlab.run(raw, engine=engine)
    assert results.run["engine"] == [engine]
    _, configurations = expand(raw)
    fresh, _ = build_agents(configurations, "python")
    expected = {"sarsa": "sarsa_lambda", "q_learning": "watkins_q", "true_online_sarsa": "true_online_sarsa"}[rule]
    assert parts_of(fresh[0]).rule.name == expected
    for k, agent in enumerate(fresh):
        w, lengths = book_run(agent, agent.study, python_path=engine == "python")
        assert results.episodes.loc[results.episodes["agent"] == k, "length"].tolist() == lengths
        assert np.array_equal(results.learned[f"{k}/w"], w)
        assert np.abs(w).sum() > 0


def test_true_online_sarsa_by_hand():
    """Two steps with x(S0) = (1, 0), x(S1) = (0, 1), x(S2) = (1, 1), one action, α = 0.5, γ = 1, λ = 0.5."""
    step = step_module(LEARNERS["linear"], RULES["true_online_sarsa"])
    w = np.zeros((1, 2))
    R, S, Z = (0.5,), np.zeros((1, 1)), linear.trace_new(w, True)
    step.start_episode(S, Z)
    q, q_next = np.zeros(1), np.zeros(1)
    xs = [np.array([1.0, 0.0]), np.array([0.0, 1.0]), np.array([1.0, 1.0])]

    def transition(x, x2, reward, terminal):
        step.behaviour_values(w, R, S, x, (), q)
        step.behaviour_values(w, R, S, x2, (), q_next)
        return step.learn_step(w, R, S, Z, (), 0, x, x2, q, q_next, 0, reward, 1.0, terminal, 0.5, 0.0,
                               np.ones(4, dtype=np.uint64))

    # 1: Q = 0, Q′ = 0, δ = 1; z = 0.5·0 + (1 − 0)·x = (1, 0); w = 0.5·(1 + 0 − 0)·z − 0 = (0.5, 0); Q_old = Q′ = 0.
    assert transition(xs[0], xs[1], 1.0, False) == 1.0
    assert np.array_equal(w, [[0.5, 0.0]]) and np.array_equal(Z[0], [1.0, 0.0]) and S[0, 0] == 0.0
    # 2: Q = wᵀx(S1) = 0, Q′ = wᵀx(S2) = 0.5, δ = 0 + 0.5 − 0 = 0.5; zᵀx = 0, z = 0.5·(1, 0) + (0, 1) = (0.5, 1);
    #    w = (0.5, 0) + 0.5·0.5·(0.5, 1) = (0.625, 0.25); Q_old = 0.5.
    assert transition(xs[1], xs[2], 0.0, False) == 0.5
    assert np.array_equal(w, [[0.625, 0.25]]) and np.array_equal(Z[0], [0.5, 1.0]) and S[0, 0] == 0.5
    # 3 (terminal): Q = wᵀx(S2) = 0.875, δ = 1 − 0.875 = 0.125; zᵀx = 1.5,
    #    z = 0.5·(0.5, 1) + (1 − 0.5·0.5·1.5)·(1, 1) = (0.25, 0.5) + 0.625 = (0.875, 1.125);
    #    w += 0.5·(0.125 + 0.875 − 0.5)·z − 0.5·(0.875 − 0.5)·x = 0.25·z − 0.1875·(1, 1)
    #      = (0.625 + 0.21875 − 0.1875, 0.25 + 0.28125 − 0.1875) = (0.65625, 0.34375).
    assert transition(xs[2], xs[0], 1.0, True) == 0.125
    assert np.array_equal(Z[0], [0.875, 1.125])
    assert np.array_equal(w, [[0.65625, 0.34375]])
    step.start_episode(S, Z)
    assert not Z[0].any() and S[0, 0] == 0.0


@pytest.mark.parametrize("learner,key", [
    ({"rule": "true_online_sarsa"}, "learner.lambda"),
    ({"rule": "true_online_sarsa", "lambda": 0.5, "traces": "replacing"}, "learner.traces"),
])
def test_true_online_sarsa_refusals_name_the_key(learner, key):
    from tdlab.errors import UserError

    raw = _study(POLY, "sarsa", 0.5)
    raw["learner"] = {"kind": "linear", "alpha": 0.05, "gamma": 0.99, **learner}
    with pytest.raises(UserError, match=key.replace(".", r"\.")):
        tdlab.api.prepare(raw)


def test_true_online_sarsa_refuses_tabular_and_per_feature_step_sizes():
    from tdlab.errors import UserError

    tabular = {"name": "t", "env": {"id": "tdlab/Chain-v0"}, "episodes": 1, "seeds": 1,
               "learner": {"kind": "tabular", "rule": "true_online_sarsa", "lambda": 0.5, "alpha": 0.1, "gamma": 1}}
    with pytest.raises(UserError, match="learner.rule"):
        tdlab.api.prepare(tabular)
    with pytest.raises(UserError, match="features.step_sizes"):
        tdlab.api.prepare(_study({"kind": "fourier", "order": 2, "step_sizes": "inverse_norm"},
                                 "true_online_sarsa", 0.5))
