"""Greedy evaluation during training, the visit-count step size, and the discounted return."""

import numpy as np
import pandas as pd
import pytest

import tdlab
from tdlab.errors import UserError
from tdlab.learners import td

from conftest import tiny_linear_study
import gridwalk_envs

CHAIN = {
    "name": "chain",
    "env": {"id": "tdlab/Chain-v0", "n_states": 6, "max_episode_steps": 30, "step_reward": -0.1},
    "learner": {"kind": "tabular", "alpha": {"kind": "visits", "power": 0.8}, "gamma": 0.9},
    "exploration": {"epsilon": 0.3},
    "episodes": 40, "seeds": 3, "test_episodes": 2,
}


def _train(episodes: pd.DataFrame) -> pd.DataFrame:
    return episodes[episodes["phase"] == "train"].drop(columns=["trained_episodes"], errors="ignore") \
        .reset_index(drop=True)


@pytest.mark.parametrize("engine", ["compiled", "python"])
def test_evaluation_runs_greedy_episodes_between_blocks_without_changing_training(engine):
    raw = tiny_linear_study(episodes=25, seeds=2, test_episodes=3)
    plain = tdlab.run(raw, engine=engine)
    evaluated = tdlab.run({**raw, "evaluation": {"every": 10, "episodes": 4}}, engine=engine)
    # Training (and the weights it learns) are the same with or without evaluation.
    train_plain, train_eval = _train(plain.episodes), _train(evaluated.episodes)
    pd.testing.assert_frame_equal(train_plain[train_eval.columns], train_eval, check_categorical=False)
    for key, w in plain.learned.items():
        assert np.array_equal(w, evaluated.learned[key]), key
    pd.testing.assert_series_equal(
        plain.episodes.loc[plain.episodes["phase"] == "test", "return"].reset_index(drop=True),
        evaluated.episodes.loc[evaluated.episodes["phase"] == "test", "return"].reset_index(drop=True))
    evals = evaluated.episodes[evaluated.episodes["phase"] == "eval"]
    assert len(evals) == 2 * 2 * (25 // 10) * 4  # configurations × seeds × rounds × episodes
    assert sorted(evals["trained_episodes"].unique()) == [10, 20]
    assert (evals["epsilon"] == 0.0).all()
    assert list(evals.groupby("agent")["episode"].apply(list).iloc[0]) == list(range(8))
    assert evaluated.episodes["phase"].cat.categories.tolist() == ["train", "eval", "test"]


def test_evaluation_episodes_are_greedy_and_agree_with_a_policy_held_fixed():
    """An agent evaluated after its last training episode is tested too: on the deterministic chain
    the two greedy runs of the same weights are the same episode."""
    raw = dict(CHAIN, evaluation={"every": 40, "episodes": 2})
    raw["learner"] = {"kind": "tabular", "alpha": 0.5, "gamma": 0.9}
    results = tdlab.run(raw)
    e = results.episodes
    last_eval = e[(e["phase"] == "eval") & (e["trained_episodes"] == 40)]
    test = e[e["phase"] == "test"]
    assert last_eval.groupby("agent")["length"].first().equals(test.groupby("agent")["length"].first())


def test_evaluation_every_more_than_the_training_is_refused():
    with pytest.raises(UserError, match="evaluation.every"):
        tdlab.run({**CHAIN, "evaluation": {"every": 41}})
    with pytest.raises(UserError, match="evaluation.episodes"):
        tdlab.run({**CHAIN, "evaluation": {"every": 5, "episodes": 0}})


def test_visit_step_size_is_one_over_the_count_to_the_power():
    visits = np.zeros((2, 3))
    assert [td.visit_step_size(visits, 1, 2, 1.0) for _ in range(4)] == [1.0, 0.5, 1 / 3, 0.25]
    assert visits[1, 2] == 4 and visits.sum() == 4
    assert td.visit_step_size(visits, 0, 0, 0.8) == 1.0 and td.visit_step_size(visits, 0, 0, 0.8) == 2 ** -0.8


@pytest.mark.parametrize("power", [1.0, 0.7])
def test_visit_count_step_size_against_a_hand_computed_sequence(power):
    """One state, one action, one step per episode: Q_n = Q_{n−1} + n^−ω (R_n − Q_{n−1}); ω = 1 is the mean."""
    results = tdlab.run({"name": "coin", "env": {"id": "tdlabtest/Coin-v0", "import": "gridwalk_envs"},
                         "learner": {"kind": "tabular", "alpha": {"kind": "visits", "power": power}, "gamma": 0.9,
                                     "q_init": 5.0},
                         "episodes": 20, "seeds": 1})
    rewards = [gridwalk_envs.Coin.REWARDS[k % 7] for k in range(20)]
    q = 5.0
    for n, r in enumerate(rewards, start=1):
        q += n ** -power * (r - q)
    assert results.learned["0/w"][0, 0] == pytest.approx(q, abs=1e-12)
    assert results.learned["0/visits"][0, 0] == 20
    if power == 1.0:
        assert q == pytest.approx(np.mean(rewards), abs=1e-12)


def test_both_engines_learn_the_same_with_visit_counts():
    compiled = tdlab.run(CHAIN, engine="compiled")
    python = tdlab.run(CHAIN, engine="python")
    for k in range(3):
        assert np.array_equal(compiled.learned[f"{k}/w"], python.learned[f"{k}/w"])
        assert np.array_equal(compiled.learned[f"{k}/visits"], python.learned[f"{k}/visits"])
    assert compiled.learned["0/visits"].sum() == compiled.episodes.loc[
        compiled.episodes["phase"] == "train"].query("agent == 0")["length"].sum()  # one count per update


def test_the_visit_count_step_size_is_tabular_only():
    with pytest.raises(UserError, match="learner.alpha: the visit-count step size"):
        tdlab.run(tiny_linear_study(grid={}, learner={"kind": "linear", "alpha": {"kind": "visits"}, "gamma": 0.9}))


@pytest.mark.parametrize("engine", ["compiled", "python"])
def test_the_discounted_return_is_the_sum_of_discounted_rewards(engine):
    results = tdlab.run(tiny_linear_study(grid={}, seeds=2, episodes=10), engine=engine)
    e = results.episodes
    gamma = 0.99  # CartPole pays 1 per step: Σ_{t<T} γ^t = (1 − γ^T) / (1 − γ)
    expected = (1 - gamma ** e["length"]) / (1 - gamma)
    assert np.allclose(e["discounted_return"], expected, rtol=1e-12)
    assert (e["discounted_return"] < e["return"]).all()
