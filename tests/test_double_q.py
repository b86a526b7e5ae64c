"""Double Q-learning (S&B §6.7): hand-worked updates, both engines, the book's box, and what the run folder keeps."""

import numpy as np
import pytest

from tdlab.agent import load_agent
from tdlab.api import prepare, run
from tdlab.engine import build_agents, simulate
from tdlab.engine.assemble import step_module
from tdlab.engine.parts import LEARNERS, RULES
from tdlab.streams import kernel_state, uniform
from tdlab.envs.compiled import COMPILED_ENVS
from tdlab.errors import UserError
from tdlab.experiment.study import expand
from tdlab.exploration.schedules import encode, epsilon_at
from tdlab.export import export_policy, policy_dict
from tdlab.learners import td

from reference_car import ReferenceCar


def _stream_with_first_draw(below_half: bool) -> np.ndarray:
    """An acting stream whose next uniform draw is below ½ (Q1 is updated) or not (Q2)."""
    for seed in range(100):
        rng = kernel_state(seed, 0)
        if (uniform(rng.copy()) < 0.5) == below_half:
            return rng
    raise AssertionError("no stream found")


def _step(w, w2, s, a, reward, s_next, terminal, rng, alpha=0.5, gamma=0.5):
    """One transition through the rule part, with the behaviour's values computed as the loop does."""
    step = step_module(LEARNERS["tabular"], RULES["double_q"])
    R, scratch = (w2,), np.zeros((2, w.shape[0]))
    q, q_next = np.zeros(w.shape[0]), np.zeros(w.shape[0])
    step.behaviour_values(w, R, scratch, s, (), q)
    step.behaviour_values(w, R, scratch, s_next, (), q_next)
    delta = step.learn_step(w, R, scratch, np.zeros(0), (), a, s, s_next, q, q_next, 0, reward, gamma, terminal,
                            alpha, 0.1, rng)
    return delta, q_next


def _tables():
    # w[a, s]: Q1(s=2, ·) = (0, 4) so argmax_a Q1(2, a) = 1; Q2(s=2, ·) = (0, 2) so argmax_a Q2(2, a) = 1.
    Q1 = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 4.0]])
    Q2 = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 2.0]])
    return Q1, Q2


def test_double_q_updates_q1_toward_q2_at_q1s_argmax_by_hand():
    Q1, Q2 = _tables()
    rng = _stream_with_first_draw(below_half=True)
    delta, q_next = _step(Q1, Q2, s=0, a=0, reward=2.0, s_next=2, terminal=False, rng=rng)
    # δ = R + γ Q2(2, argmax Q1(2, ·) = 1) − Q1(0, 0) = 2 + 0.5·2 − 1 = 2; Q1(0, 0) = 1 + 0.5·2 = 2.
    assert delta == 2.0
    assert Q1[0, 0] == 2.0 and Q2[0, 0] == 1.0
    assert np.array_equal(q_next, [0.0, 6.0])  # Q1(2, ·) + Q2(2, ·), refreshed


def test_double_q_updates_q2_toward_q1_at_q2s_argmax_by_hand():
    Q1, Q2 = _tables()
    rng = _stream_with_first_draw(below_half=False)
    delta, _ = _step(Q1, Q2, s=0, a=0, reward=2.0, s_next=2, terminal=False, rng=rng)
    # δ = R + γ Q1(2, argmax Q2(2, ·) = 1) − Q2(0, 0) = 2 + 0.5·4 − 1 = 3; Q2(0, 0) = 1 + 0.5·3 = 2.5.
    assert delta == 3.0
    assert Q2[0, 0] == 2.5 and Q1[0, 0] == 1.0


def test_double_q_does_not_bootstrap_from_a_terminal_state():
    Q1, Q2 = _tables()
    rng = _stream_with_first_draw(below_half=True)
    delta, _ = _step(Q1, Q2, s=0, a=0, reward=2.0, s_next=2, terminal=True, rng=rng)
    assert delta == 1.0 and Q1[0, 0] == 1.5  # δ = R − Q1(0, 0)


def _study(**learner):
    return {"name": "double", "env": {"id": "CliffWalking-v1", "max_episode_steps": 40},
            "learner": {"kind": "tabular", "rule": "double_q", "alpha": 0.5, "gamma": 0.9, **learner},
            "exploration": {"epsilon": 0.2}, "episodes": 30, "seeds": 3}


def book_double_q(agent, study):
    """S&B's box (§6.7), transcribed: Q1 and Q2 as plain arrays, one updated per step with probability ½."""
    Q1, Q2 = np.array(agent.w, copy=True) * 0 + study.learner.q_init, np.array(agent.w2) * 0 + study.learner.q_init
    rng = kernel_state(study.seed, agent.seed_index)
    spec = COMPILED_ENVS[study.env.id]
    env, params = spec.functions, spec.params(study.env.id, study.env_kwargs())
    kind, eps_params = encode(study.exploration.epsilon, study.episodes)
    alpha, gamma, cap = study.learner.alpha, study.learner.gamma, study.env.max_episode_steps
    returns = []
    for e in range(study.episodes):
        eps = epsilon_at(kind, eps_params, e)
        state, obs = np.zeros(8), np.zeros(1)
        env.kernel_reset(params, state, obs, rng)
        s = int(obs[0])
        a = td.epsilon_greedy(Q1[:, s] + Q2[:, s], eps, rng)
        G, t = 0.0, 0
        while True:
            r, terminal = env.kernel_step(params, state, a, obs)
            s2 = int(obs[0])
            t += 1
            G += r
            this, other = (Q1, Q2) if uniform(rng) < 0.5 else (Q2, Q1)
            target = r if terminal else r + gamma * other[td.greedy(np.ascontiguousarray(this[:, s2]), rng), s2]
            this[a, s] += alpha * (target - this[a, s])
            if terminal or t >= cap:
                break
            a = td.epsilon_greedy(Q1[:, s2] + Q2[:, s2], eps, rng)
            s = s2
        returns.append(G)
    return Q1, Q2, np.array(returns)


@pytest.mark.parametrize("q_init", [0.0, -1.0])
def test_both_engines_equal_the_books_double_q_box(q_init):
    _, configurations = expand(_study(q_init=q_init))
    runs = {}
    for engine in ("compiled", "python"):
        agents, compiled = build_agents(configurations, engine)
        assert all(compiled) == (engine == "compiled")
        log = simulate(agents, compiled)
        runs[engine] = agents, log
    agents, log = runs["compiled"]
    python_agents, python_log = runs["python"]
    for agent, other in zip(agents, python_agents):
        Q1, Q2, returns = book_double_q(agent, agent.study)
        assert np.array_equal(agent.w, Q1) and np.array_equal(agent.w2, Q2)
        assert np.array_equal(other.w, Q1) and np.array_equal(other.w2, Q2)
        assert np.array_equal(log.returns[agent.index], returns)
        assert np.array_equal(python_log.returns[agent.index], returns)
        assert not np.array_equal(Q1, Q2)  # the two estimates differ: each saw about half the updates


def test_a_single_estimate_variant_of_the_box_ends_elsewhere():
    """The reference can tell: updating Q1 at every step (Q-learning on Q1 with Q2 = Q1's start) differs."""
    _, configurations = expand(_study())
    agents, compiled = build_agents(configurations, "compiled")
    simulate(agents, compiled)
    Q1, _, _ = book_double_q(agents[0], agents[0].study)
    assert np.array_equal(agents[0].w, Q1)
    assert np.abs(agents[0].w).sum() > 0 and np.abs(agents[0].w2).sum() > 0


def test_the_run_folder_keeps_both_estimates_and_the_policy_acts_on_their_sum(tmp_path):
    study = {**_study(), "seeds": 2, "test_episodes": 2}
    out = tmp_path / "run"
    results = run(study, out=out, plots=False)
    learned = np.load(out / "learned.npz")
    for k in range(2):
        w1, w2 = learned[f"{k}/w1"], learned[f"{k}/w2"]
        assert not np.array_equal(w1, w2)
        assert np.array_equal(learned[f"{k}/w"], w1 + w2)
        trained = load_agent(out, k)
        assert np.array_equal(trained.w, w1 + w2)
        for s in range(48):
            assert trained.act(s) == int(np.argmax((w1 + w2)[:, s]))  # lowest index on ties, as argmax
        policy = policy_dict(trained)
        assert np.array_equal(np.array(policy["q_table"], dtype=float).T, w1 + w2)  # state-major in the file
        exported = export_policy(out, k, tmp_path / f"policy{k}.json")  # the runtime reads the sum back
        for s in range(48):
            assert exported.q_values(s) == [float(v) for v in (w1 + w2)[:, s]]
            assert exported.act(s) == trained.act(s)
    assert results.learned["0/w"].shape == (4, 48)


def test_double_q_refuses_the_visit_count_step_size():
    with pytest.raises(UserError, match="learner.alpha"):
        prepare(_study(alpha={"kind": "visits"}))


def test_a_resumed_double_q_run_keeps_q2_and_ends_with_the_uninterrupted_folder(tmp_path):
    """Q2 is learned state: the kept population state holds it (an ndarray field of the agent)."""
    import tdlab
    from run_folders import assert_same_run_folder
    from tdlab.engine.state import agent_array_names

    study = {**_study(), "episodes": 60, "seeds": 2, "test_episodes": 2}
    assert "w2" in agent_array_names(prepare(study).agents[0])
    tdlab.run(study, out=tmp_path / "reference")
    seen = [0]

    def interrupt(episodes, steps):
        seen[0] += 1
        if seen[0] == 20:
            raise KeyboardInterrupt

    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        tdlab.run(study, out=out, checkpoint_every=0, progress=interrupt)
    results = tdlab.run(study, out=out, resume=True)
    assert results.run["executor"]["resumed"]["episodes"] > 0
    assert_same_run_folder(tmp_path / "reference", out)


def test_the_memory_estimate_counts_both_estimates():
    single, double = (prepare(_study(rule=rule)).budget for rule in ("q_learning", "double_q"))
    tables = {p.name: p.bytes for p in single.memory}, {p.name: p.bytes for p in double.memory}
    name = next(n for n in tables[0] if "Q-tables" in n or "tables" in n.lower())
    assert tables[1][name] == 2 * tables[0][name]


# ------------------------------------------------------------------ linear learners: dense features and tiles
def _linear_study(features):
    return {"name": "double-linear", "env": {"id": "MountainCar-v0", "max_episode_steps": 60}, "features": features,
            "learner": {"kind": "linear", "rule": "double_q", "alpha": 0.05, "gamma": 0.99},
            "exploration": {"epsilon": 0.3}, "episodes": 4, "seeds": 2}


def book_double_q_linear(agent, study, python_path):
    """§6.7's box with q_i(s, a) = w_iᵀ x(s, a): one weight matrix updated per step, x from the agent's featurizer."""
    from tdlab.engine.python_runner import Featurizer

    tiled = agent.tile_coding is not None
    featurize = Featurizer(agent)
    W1, W2 = np.zeros_like(agent.w), np.zeros_like(agent.w)
    rng = kernel_state(study.seed, agent.seed_index)
    kind, eps_params = encode(study.exploration.epsilon, study.episodes)
    alpha, gamma = study.learner.alpha, study.learner.gamma
    car = ReferenceCar(study, agent.seed_index, rng, python_path)

    def features(obs, insert):
        x = np.zeros(agent.tile_coding.tilings, dtype=np.int64) if tiled else np.zeros(W1.shape[1])
        featurize(obs, x, insert)
        return x

    def q(W, x):
        if tiled:
            return np.array([sum(W[a, i] for i in x if i >= 0) for a in range(W.shape[0])])
        return np.array([td.linear_value(W, a, x) for a in range(W.shape[0])])

    lengths = []
    for e in range(study.episodes):
        eps = epsilon_at(kind, eps_params, e)
        obs = car.reset()
        x = features(obs, True)
        a = td.epsilon_greedy(q(W1, x) + q(W2, x), eps, rng)
        t = 0
        while True:
            obs, r, terminal, truncated = car.step(a)
            t += 1
            x2 = features(obs, not terminal)
            this, other = (W1, W2) if uniform(rng) < 0.5 else (W2, W1)
            target = r if terminal else r + gamma * q(other, x2)[td.greedy(q(this, x2), rng)]
            delta = target - q(this, x)[a]
            if tiled:
                for i in x:
                    if i >= 0:
                        this[a, i] += alpha * delta
            else:
                this[a] += (alpha * delta) * x
            if terminal or truncated:
                break
            x = x2
            a = td.epsilon_greedy(q(W1, x) + q(W2, x), eps, rng)
        lengths.append(t)
    car.close()
    return W1, W2, lengths


@pytest.mark.parametrize("engine", ["compiled", "python"])
@pytest.mark.parametrize("features", [{"kind": "polynomial", "order": 2},
                                      {"kind": "tiles", "tilings": 4, "tiles": 4, "iht_size": 256}])
def test_linear_double_q_on_both_engines_equals_the_books_box(features, engine):
    import tdlab

    raw = _linear_study(features)
    results = tdlab.run(raw, engine=engine)
    assert results.run["engine"] == [engine]
    _, configurations = expand(raw)
    fresh, _ = build_agents(configurations, "python")
    for k, agent in enumerate(fresh):
        W1, W2, lengths = book_double_q_linear(agent, agent.study, python_path=engine == "python")
        assert results.episodes.loc[results.episodes["agent"] == k, "length"].tolist() == lengths
        assert np.array_equal(results.learned[f"{k}/w1"], W1) and np.array_equal(results.learned[f"{k}/w2"], W2)
        assert np.array_equal(results.learned[f"{k}/w"], W1 + W2)
        assert np.abs(W1).sum() > 0 and np.abs(W2).sum() > 0
