"""One greedy choice everywhere: the test phase, ``act``, rendering, export and the runtime.

A trained agent's greedy action is ``argmax_a q(s, a)`` with ties to the lowest
index.  The agents here have ties almost everywhere (greedy, Q₀ = 0, a few
episodes), so any place that broke ties another way would choose differently.
"""

import numpy as np
import pytest

import tdlab
from tdlab.agent import load_agent
from tdlab.export import export_policy
from tdlab.learners import td
from tdlab.video import record_episodes


def test_greedy_first_takes_the_lowest_index_on_ties():
    rng = np.random.default_rng(3)
    for _ in range(2000):
        q = rng.integers(-2, 2, size=rng.integers(1, 6)).astype(float)  # many ties
        expected = int(np.flatnonzero(q == q.max())[0])
        assert td.greedy_first(q) == expected


def test_choose_is_random_on_ties_while_training_and_lowest_index_when_evaluated():
    from tdlab.streams import kernel_state

    rng = kernel_state(0, 0)
    q = np.zeros(3)
    training = {int(td.choose(q, 0.0, True, rng)) for _ in range(200)}
    assert training == {0, 1, 2}  # ε = 0 still breaks training's ties at random
    assert {int(td.choose(q, 0.0, False, rng)) for _ in range(200)} == {0}


ROBOT_GREEDY = {
    "name": "robot-greedy-ties",
    "env": {"id": "tdlab/CollisionAvoidance-v0", "rays": [-60, 0, 60], "max_episode_steps": 300},
    "features": {"kind": "bins", "preset": "thesis"},
    "learner": {"kind": "tabular", "rule": "q_learning", "alpha": 0.015, "gamma": 0.8, "q_init": 0.0},
    "exploration": {"epsilon": 0.0},
    "episodes": 3, "seeds": 4, "seed": 0, "test_episodes": 2,
}


@pytest.mark.parametrize("engine", ["compiled", "python"])
def test_test_phase_act_render_and_runtime_make_the_same_episode(tmp_path, engine):
    """The robot's start is fixed, so the greedy episode is one trajectory: every consumer must retrace it."""
    results = tdlab.run(ROBOT_GREEDY, engine=engine)
    run_dir = tmp_path / "run"
    results.save(run_dir, plots=False)
    test = results.episodes[results.episodes["phase"] == "test"]
    for k in range(ROBOT_GREEDY["seeds"]):
        rows = test[test["agent"] == k]
        assert rows["return"].nunique() == 1 and rows["length"].nunique() == 1  # greedy: no randomness left
        test_return, test_length = float(rows["return"].iloc[0]), int(rows["length"].iloc[0])

        trained = load_agent(run_dir, k)
        q_table = trained.w
        assert (q_table == 0).all(axis=0).mean() > 0.5  # ties in most states: the test means something
        env = trained.make_env()
        G, T = trained.run_episode(env, seed=0)
        env.close()
        assert (G, T) == pytest.approx((test_return, test_length))

        recorded = record_episodes(trained, 1, seed=0)[0]
        assert (recorded.episode_return, recorded.steps) == pytest.approx((test_return, test_length))

        policy = export_policy(run_dir, k, tmp_path / f"policy{k}.json")
        env = trained.make_env()
        obs, _ = env.reset(seed=0)
        G, T, done = 0.0, 0, False
        while not done:
            a = policy.act([float(v) for v in obs])
            assert a == trained.act(obs)
            obs, r, terminated, truncated, _ = env.step(a)
            G, T, done = G + float(r), T + 1, terminated or truncated
        env.close()
        assert (G, T) == pytest.approx((test_return, test_length))
