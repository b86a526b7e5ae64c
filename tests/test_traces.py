"""Eligibility traces: SARSA(λ) (S&B §12.7) and Watkins's Q(λ) (§12.10) by hand, the listed traces against a
full table, both engines against a plain transcription of the books' boxes, and the schema's refusals."""

import numpy as np
import pytest

from tdlab.api import prepare
from tdlab.engine import build_agents, simulate
from tdlab.engine.assemble import step_module
from tdlab.engine.parts import LEARNERS, RULES, parts_of
from tdlab.streams import kernel_state
from tdlab.envs.compiled import COMPILED_ENVS
from tdlab.errors import UserError
from tdlab.experiment.study import expand
from tdlab.exploration.schedules import encode, epsilon_at
from tdlab.learners import sparse_linear, tabular, td


# ------------------------------------------------------------------ the listed traces equal a full table
@pytest.mark.parametrize("replacing", [0, 1])
def test_listed_traces_equal_a_full_table_step_for_step(replacing):
    """Random visits, TD errors and decays (0 among them, Watkins's cut) on a 2 × 50 table."""
    gen = np.random.default_rng(3)
    w = gen.normal(size=(2, 50))
    w_full, z_full = w.copy(), np.zeros_like(w)
    Z = tabular.trace_new(w, True)
    for episode in range(5):
        tabular.trace_clear(Z)
        z_full[:] = 0.0
        for t in range(60):
            a, s = int(gen.integers(2)), int(gen.integers(0, 12))  # a few states, so traces overlap
            alpha, delta = 0.1, float(gen.normal())
            decay = 0.0 if gen.uniform() < 0.1 else 0.9 * 0.8
            tabular.trace_visit(Z, w, a, s, replacing)
            tabular.trace_update(w, Z, alpha, delta, decay, ())
            # The full table, as the book writes it.
            z_full[a, s] = 1.0 if replacing else z_full[a, s] + 1.0
            w_full += (alpha * delta) * z_full
            z_full *= decay
            assert np.array_equal(w, w_full)
            assert np.array_equal(Z[0].reshape(w.shape), z_full)
    assert Z[3][0] <= 24  # only the pairs visited since the last clear are walked


def test_listed_traces_over_active_tiles_equal_a_full_table():
    gen = np.random.default_rng(5)
    w = gen.normal(size=(3, 40))
    w_full, z_full = w.copy(), np.zeros_like(w)
    Z = sparse_linear.trace_new(w, True)
    for t in range(80):
        a = int(gen.integers(3))
        idx = gen.integers(-1, 40, size=4)  # −1: no tile; a repeated tile counts twice
        delta = float(gen.normal())
        sparse_linear.trace_visit(Z, w, a, idx, 0)
        sparse_linear.trace_update(w, Z, 0.05, delta, 0.7, ())
        for i in idx:
            if i >= 0:
                z_full[a, i] += 1.0
        w_full += (0.05 * delta) * z_full
        z_full *= 0.7
        assert np.array_equal(w, w_full)


# ------------------------------------------------------------------ hand-worked episodes
def _episode(rule, replacing, w, transitions, alpha=0.5, gamma=1.0, lam=0.5):
    """Run ``transitions`` (s, a, R, s′, a′, terminal) through the rule part as the loop calls it."""
    step = step_module(LEARNERS["tabular"], RULES[rule])
    R, scratch = (lam, replacing), np.zeros((0, w.shape[0]))
    Z = tabular.trace_new(w, True)
    tabular.trace_clear(Z)
    q, q_next = np.zeros(w.shape[0]), np.zeros(w.shape[0])
    deltas = []
    for s, a, r, s2, a2, terminal in transitions:
        step.behaviour_values(w, R, scratch, s, (), q)
        step.behaviour_values(w, R, scratch, s2, (), q_next)
        deltas.append(step.learn_step(w, R, scratch, Z, (), a, s, s2, q, q_next, a2, r, gamma, terminal, alpha,
                                      0.1, np.ones(4, dtype=np.uint64)))
    return deltas, Z[0].reshape(w.shape)


# S0 →(A=0, R=0)→ S1 →(A=1, R=0)→ S0 →(A=0, R=1)→ terminal;  w[a, s] = Q(s, a).
EPISODE = [(0, 0, 0.0, 1, 1, False), (1, 1, 0.0, 0, 0, False), (0, 0, 1.0, 2, 0, True)]


def test_sarsa_lambda_accumulating_traces_by_hand():
    w = np.zeros((2, 3))
    deltas, _ = _episode("sarsa_lambda", 0, w, EPISODE)
    # δ1 = δ2 = 0; z(0,0) = 1 → 0.5 → 0.25; z(1,1) = 1 → 0.5.  δ3 = 1 − 0 = 1, z(0,0) = 0.25 + 1 = 1.25:
    # Q(0,0) = 0.5 · 1 · 1.25 = 0.625, Q(1,1) = 0.5 · 1 · 0.5 = 0.25.
    assert deltas == [0.0, 0.0, 1.0]
    assert np.array_equal(w, [[0.625, 0.0, 0.0], [0.0, 0.25, 0.0]])


def test_sarsa_lambda_replacing_traces_by_hand():
    w = np.zeros((2, 3))
    _episode("sarsa_lambda", 1, w, EPISODE)
    # As above, but z(0,0) ← 1 at the third step: Q(0,0) = 0.5, Q(1,1) = 0.25.
    assert np.array_equal(w, [[0.5, 0.0, 0.0], [0.0, 0.25, 0.0]])


def test_watkins_q_lambda_cuts_the_traces_after_an_exploratory_action_by_hand():
    w = np.zeros((2, 3))
    w[0, 1] = 1.0  # Q(1, 0) = 1: in S1 the greedy action is 0, so A′ = 1 at the first step is exploratory
    deltas, z = _episode("watkins_q", 0, w, EPISODE)
    # 1: δ = 0 + max Q(1, ·) − Q(0, 0) = 1, z(0,0) = 1, Q(0,0) = 0.5; A′ = 1 not greedy: z ← 0.
    # 2: δ = 0 + max Q(0, ·) − Q(1, 1) = 0.5, z(1,1) = 1, Q(1,1) = 0.25; A′ = 0 greedy: z(1,1) = 0.5.
    # 3: δ = 1 − Q(0, 0) = 0.5, z(0,0) = 1: Q(0,0) = 0.5 + 0.25 = 0.75, Q(1,1) = 0.25 + 0.125 = 0.375.
    assert deltas == [1.0, 0.5, 0.5]
    assert np.array_equal(w, [[0.75, 1.0, 0.0], [0.0, 0.375, 0.0]])
    # Without the cut (SARSA(λ)'s traces) z(0,0) would have been 0.25 + 1 at the last step.
    w_uncut = np.zeros((2, 3))
    w_uncut[0, 1] = 1.0
    _episode("sarsa_lambda", 0, w_uncut, [(0, 0, 0.0, 1, 1, False)])
    assert w_uncut[0, 0] == 0.0  # SARSA bootstraps on Q(1, A′ = 1) = 0, Q-learning on the max


# ------------------------------------------------------------------ both engines and the books' boxes
def _study(rule, lam, traces=None, **changes):
    learner = {"kind": "tabular", "rule": rule, "alpha": 0.4, "gamma": 0.95, "lambda": lam}
    if traces is not None:
        learner["traces"] = traces
    return {"name": "traces", "env": {"id": "CliffWalking-v1", "max_episode_steps": 50}, "learner": learner,
            "exploration": {"epsilon": 0.2}, "episodes": 25, "seeds": 3, **changes}


def book_lambda(agent, study, watkins):
    """SARSA(λ) (§12.7's box with a one-hot x(s, a)) or Watkins's Q(λ) (1998 §7.6), on a full table z."""
    Q = np.zeros_like(agent.w) + study.learner.q_init
    rng = kernel_state(study.seed, agent.seed_index)
    spec = COMPILED_ENVS[study.env.id]
    env, params = spec.functions, spec.params(study.env.id, study.env_kwargs())
    kind, eps_params = encode(study.exploration.epsilon, study.episodes)
    alpha, gamma, lam = study.learner.alpha, study.learner.gamma, study.learner.lambda_
    replacing, cap = study.learner.traces == "replacing", study.env.max_episode_steps
    returns = []
    for e in range(study.episodes):
        eps = epsilon_at(kind, eps_params, e)
        z = np.zeros_like(Q)
        state, obs = np.zeros(8), np.zeros(1)
        env.kernel_reset(params, state, obs, rng)
        s = int(obs[0])
        a = td.epsilon_greedy(Q[:, s].copy(), eps, rng)
        G, t = 0.0, 0
        while True:
            r, terminal = env.kernel_step(params, state, a, obs)
            s2 = int(obs[0])
            t += 1
            G += r
            a2 = td.epsilon_greedy(Q[:, s2].copy(), eps, rng) if not terminal else 0
            best = Q[:, s2].max()
            greedy = Q[a2, s2] == best  # A′ ties for the max: A* = A′ (before the update)
            target_next = best if watkins else Q[a2, s2]
            delta = r - Q[a, s] if terminal else r + gamma * target_next - Q[a, s]
            z[a, s] = 1.0 if replacing else z[a, s] + 1.0
            Q += (alpha * delta) * z
            if watkins and not greedy:
                z[:] = 0.0
            else:
                z *= gamma * lam
            if terminal or t >= cap:
                break
            s, a = s2, a2
        returns.append(G)
    return Q, np.array(returns)


CASES = [("sarsa", 0.9, "replacing"), ("sarsa", 0.8, "accumulating"), ("sarsa", 0.0, None),
         ("q_learning", 0.9, "replacing"), ("q_learning", 0.7, None)]


@pytest.mark.parametrize("rule,lam,traces", CASES)
def test_both_engines_equal_the_books_trace_boxes(rule, lam, traces):
    _, configurations = expand(_study(rule, lam, traces))
    runs = {}
    for engine in ("compiled", "python"):
        agents, compiled = build_agents(configurations, engine)
        assert all(compiled) == (engine == "compiled")
        runs[engine] = agents, simulate(agents, compiled)
    (agents, log), (python_agents, python_log) = runs["compiled"], runs["python"]
    assert parts_of(agents[0]).rule.name == {"sarsa": "sarsa_lambda", "q_learning": "watkins_q"}[rule]
    for agent, other in zip(agents, python_agents):
        Q, returns = book_lambda(agent, agent.study, watkins=rule == "q_learning")
        assert np.array_equal(agent.w, Q) and np.array_equal(other.w, Q)
        assert np.array_equal(log.returns[agent.index], returns)
        assert np.array_equal(python_log.returns[agent.index], returns)


def test_the_books_box_tells_accumulating_from_replacing_and_the_cut_from_none():
    _, configurations = expand(_study("q_learning", 0.9, "replacing"))
    agents, compiled = build_agents(configurations, "compiled")
    simulate(agents, compiled)
    study = agents[0].study
    Q, _ = book_lambda(agents[0], study, watkins=True)
    assert np.array_equal(agents[0].w, Q)
    accumulating = study.model_copy(update={"learner": study.learner.model_copy(update={"traces": "accumulating"})})
    assert not np.array_equal(book_lambda(agents[0], accumulating, watkins=True)[0], Q)
    assert not np.array_equal(book_lambda(agents[0], study, watkins=False)[0], Q)


# ------------------------------------------------------------------ the schema
def test_lambda_is_read_under_its_own_name_and_chooses_the_rule_with_traces():
    prepared = prepare(_study("sarsa", 0.5, "replacing", seeds=1, episodes=1))
    learner = prepared.agents[0].study.learner
    assert learner.lambda_ == 0.5 and learner.traces == "replacing"
    assert parts_of(prepared.agents[0]).rule.name == "sarsa_lambda"


@pytest.mark.parametrize("learner,key", [
    ({"rule": "expected_sarsa", "lambda": 0.5}, "learner.lambda"),
    ({"rule": "double_q", "lambda": 0.5}, "learner.lambda"),
    ({"rule": "sarsa", "traces": "replacing"}, "learner.traces"),
    ({"rule": "sarsa", "lambda": 1.5}, "learner.lambda"),
    ({"rule": "sarsa", "lambda": 0.5, "alpha": {"kind": "visits"}}, "learner.alpha"),
])
def test_impossible_trace_settings_are_refused_naming_the_key(learner, key):
    study = _study("sarsa", 0.5)
    study["learner"] = {k: v for k, v in study["learner"].items() if k != "lambda"} | learner
    with pytest.raises(UserError, match=key.replace(".", r"\.")):
        prepare(study)


def test_replacing_traces_on_dense_features_are_refused():
    study = {"name": "dense", "env": {"id": "CartPole-v1"}, "features": {"kind": "polynomial"},
             "learner": {"kind": "linear", "rule": "sarsa", "alpha": 0.01, "gamma": 0.99, "lambda": 0.5,
                         "traces": "replacing"}, "episodes": 1, "seeds": 1}
    with pytest.raises(UserError, match="learner.traces: replacing"):
        prepare(study)
