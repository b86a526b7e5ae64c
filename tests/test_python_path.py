"""Any Gymnasium environment runs on the python path with the same learners."""

import pytest

import tdlab
from tdlab.errors import UserError

from conftest import tiny_linear_study

FROZEN_LAKE = {
    "name": "frozen-lake",
    "env": {"id": "FrozenLake-v1", "is_slippery": False, "max_episode_steps": 100},
    "features": {"kind": "discrete"},
    "learner": {"kind": "tabular", "alpha": 0.5, "gamma": 0.95, "q_init": 0.0},
    "exploration": {"epsilon": 0.3},
    "episodes": 400,
    "seeds": 2,
    "test_episodes": 5,
}


def test_tabular_q_learning_solves_deterministic_frozen_lake():
    results = tdlab.run(FROZEN_LAKE)
    assert results.run["engine"] == ["python"]
    test = results.episodes[results.episodes["phase"] == "test"]
    assert (test["return"] == 1.0).all()
    assert (test["length"] == 6).all()  # the shortest path on the 4x4 map
    # The greedy value of the start state approaches γ^5 (reward 1 after six steps).
    Q = results.learned["0/w"]  # action-major (actions × states)
    assert Q[:, 0].max() == pytest.approx(0.95 ** 5, abs=0.02)


def test_linear_learner_on_the_python_path_uses_gymnasium_cartpole():
    results = tdlab.run(tiny_linear_study(grid={}, episodes=10, seeds=2), engine="python")
    assert results.run["engine"] == ["python"]
    assert len(results.episodes) == 2 * (10 + 3)
    assert (results.episodes["length"] <= 50).all()


def test_compiled_engine_refuses_an_environment_without_kernel():
    with pytest.raises(UserError, match="FrozenLake-v1 has no compiled kernel"):
        tdlab.run(FROZEN_LAKE, engine="compiled")


def test_box_observations_need_vector_or_binned_features():
    bad = dict(FROZEN_LAKE, env={"id": "CartPole-v1"})
    with pytest.raises(UserError, match="features.kind"):
        tdlab.run(bad, engine="python")
