"""Tile-coded studies: the schema's refusals, and the python path against a plain loop written with tiles3."""

import numpy as np
import pytest

import tdlab
from tdlab.engine import build_agents, configuration_spaces
from tdlab.engine.agents import EpisodeLog
from tdlab.streams import kernel_state
from tdlab.engine.state import PopulationState
from tdlab.errors import UserError
from tdlab.experiment.study import expand, validate
from tdlab.features import tiles as T
from tdlab.learners import td

from reference_car import ReferenceCar
from test_tiles import ReferenceIHT, reference_tiles

CAR = {
    "name": "tiles-sarsa", "env": {"id": "MountainCar-v0", "max_episode_steps": 3000},
    "features": {"kind": "tiles", "tilings": 8, "tiles": [8, 8], "iht_size": 300},
    "learner": {"kind": "linear", "rule": "sarsa", "alpha": 0.5 / 8, "gamma": 1.0},
    "exploration": {"epsilon": 0.1}, "episodes": 5, "seeds": 1, "seed": 7,
}


def plain_sarsa(study_dict, kernel_env=False):
    """Semi-gradient SARSA (S&B §10.1) with tiles3's IHT, one weight vector per action, in plain Python.

    The ε-greedy choices use tdlab's own random stream and choice function, so the
    only difference from the python path is everything else: tiles, values, updates.
    With ``kernel_env`` the car is tdlab's compiled MountainCar kernel, reset from
    that same stream, as the compiled engine runs it (Gymnasium's otherwise, as
    the python path runs it).
    """
    _, (configuration,) = expand(study_dict)
    study = configuration.study
    low, high = np.array([-1.2, -0.07]), np.array([0.6, 0.07])
    widths, tiles = (high - low).tolist(), [8.0, 8.0]
    tilings, size, alpha, epsilon = 8, study.features.iht_size, study.learner.alpha, 0.1
    iht = ReferenceIHT(size)
    w = [[0.0] * size for _ in range(3)]
    rng = kernel_state(study.seed, 0)
    env = ReferenceCar(study, 0, rng, python_path=not kernel_env)

    def active(obs, insert):
        return reference_tiles(iht, tilings, [tiles[j] * float(obs[j]) / widths[j] for j in range(2)], insert)

    def q_of(idx):
        return np.array([sum(w[a][i] for i in idx if i >= 0) if idx else 0.0 for a in range(3)])

    lengths = []
    for e in range(study.episodes):
        obs = env.reset()
        idx = active(obs, True)
        a = td.epsilon_greedy(q_of(idx), epsilon, rng)
        t = 0
        while True:
            obs, reward, terminated, truncated = env.step(a)
            t += 1
            idx_next = active(obs, not terminated)  # a terminal state's tiles are not stored
            q_next = q_of(idx_next)
            a_next = 0 if terminated else td.epsilon_greedy(q_next, epsilon, rng)
            target = reward if terminated else reward + study.learner.gamma * q_next[a_next]
            delta = target - q_of(idx)[a]
            step = alpha * delta
            for i in idx:
                w[a][i] += step
            if terminated or truncated:
                break
            idx, a = idx_next, a_next
        lengths.append(t)
    env.close()
    return np.array(w), iht, lengths


def test_the_compiled_kernel_is_the_plain_sarsa_loop_with_tiles3_too():
    results = tdlab.run(CAR, engine="compiled")
    w, iht, lengths = plain_sarsa(CAR, kernel_env=True)
    assert results.episodes["length"].tolist() == lengths
    np.testing.assert_array_equal(results.learned["0/w"], w)
    keys, counts = results.learned["0/iht_keys"], results.learned["0/iht_counts"]
    assert counts[T.COUNT] == len(iht.dictionary)
    assert all(tuple(keys[index]) == key for key, index in iht.dictionary.items())


def test_the_python_path_is_a_plain_sarsa_loop_with_tiles3():
    results = tdlab.run(CAR, engine="python")
    w, iht, lengths = plain_sarsa(CAR)
    assert results.episodes["length"].tolist() == lengths
    assert min(lengths) < 1000, lengths  # it learns to reach the goal
    np.testing.assert_array_equal(results.learned["0/w"], w)
    counts = results.learned["0/iht_counts"]
    assert counts[T.COUNT] == len(iht.dictionary) and counts[T.OVERFULL] == iht.overfull_count
    assert counts[T.COUNT] == 300 and counts[T.OVERFULL] > 0  # the table filled: hashed tiles are the same too
    keys = results.learned["0/iht_keys"]
    assert all(tuple(keys[index]) == key for key, index in iht.dictionary.items())


def test_the_table_is_learned_state_kept_by_the_population_state():
    study = {**CAR, "episodes": 2, "seeds": 2}
    _, configurations = expand(study)
    agents, compiled = build_agents(configurations)
    assert compiled == [True, True]  # tiles run on the compiled kernel
    log = EpisodeLog.for_agents(agents, compiled)
    from tdlab.engine.population import run_agents

    run_agents(agents, compiled, log)
    state = PopulationState.from_arrays(PopulationState.capture(agents, log, np.full(2, 2)).to_arrays())
    assert {"iht_keys", "iht_slots", "iht_counts"} <= set(state.arrays)
    fresh, _ = build_agents(configurations)
    state.restore(fresh, EpisodeLog.for_agents(fresh, compiled), np.zeros(2, dtype=np.int64))
    for old, new in zip(agents, fresh):
        assert old.iht_counts[T.COUNT] > 0
        for name in ("w", "iht_keys", "iht_slots", "iht_counts"):
            np.testing.assert_array_equal(getattr(old, name), getattr(new, name))


@pytest.mark.parametrize("change, message", [
    ({"iht_size": 4}, r"features: iht_size: the index hash table needs room for at least one tile per tiling"),
    ({"tilings": 0}, r"features\.tilings: Input should be greater than or equal to 1"),
    ({"tiles": 0}, r"features\.tiles"),
    ({"low": [0.0, 0.0]}, r"features: low and high: give both"),
    ({"low": [0.0, 1.0], "high": [1.0, 0.5]}, r"features: dimension 1: need low < high"),
    ({"low": [0.0], "high": [1.0], "tiles": [4, 4]}, r"features: tiles: needs one entry per entry of low and high"),
    ({"iht_size": 10 ** 9}, r"features\.iht_size: Input should be less than or equal to 10000000"),
    ({"shape": 3}, r"features\.shape: unknown key"),
])
def test_the_schema_refuses_nonsense_naming_the_key(change, message):
    with pytest.raises(UserError, match=message):
        validate({**CAR, "features": {**CAR["features"], **change}})


def test_a_tabular_learner_cannot_take_tiles_and_a_linear_one_can():
    with pytest.raises(UserError, match=r"learner\.kind: tabular needs a table index"):
        validate({**CAR, "learner": {"kind": "tabular", "alpha": 0.1, "gamma": 1.0}})
    assert validate({**CAR, "features": {"kind": "tiles"}}).features.iht_size == 4096  # the defaults


def test_bounds_come_from_the_space_or_the_study():
    with pytest.raises(UserError, match=r"features\.low: tile coding spreads features\.tiles tiles across "
                                        r"\[low, high\], but the observation space's dimension\(s\) 1, 3"):
        tdlab.run({**CAR, "env": {"id": "CartPole-v1"}, "features": {"kind": "tiles"}})
    with pytest.raises(UserError, match=r"features\.tiles: the observations have 2 dimensions, got 3 entries"):
        tdlab.run({**CAR, "features": {"kind": "tiles", "tiles": [4, 4, 4]}})
    with pytest.raises(UserError, match=r"features\.low: the observations have 2 dimensions, got 1 bounds"):
        tdlab.run({**CAR, "features": {"kind": "tiles", "low": [0.0], "high": [1.0]}})
    _, configurations = expand(CAR)
    agents, _ = build_agents(configurations)
    coding = agents[0].tile_coding
    np.testing.assert_allclose(coding.widths, [1.8, 0.14], rtol=1e-6)  # MountainCar's float32 bounds


def test_tile_coded_studies_run_on_the_compiled_kernel_with_every_rule():
    for rule in ("q_learning", "sarsa", "expected_sarsa"):
        study = {**CAR, "learner": {**CAR["learner"], "rule": rule}, "seeds": 2, "episodes": 4, "test_episodes": 2,
                 "evaluation": {"every": 2, "episodes": 1}}
        _, (configuration,) = expand(study)
        assert configuration_spaces(configuration.study, "auto").on_kernel
        results = tdlab.run(study)
        assert results.learned["1/iht_counts"][T.COUNT] > 0 and results.learned["1/w"].any()
        assert set(results.episodes["phase"]) == {"train", "eval", "test"}
