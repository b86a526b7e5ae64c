"""The textbook's feature families and the observation scaling, against hand-computed vectors and scikit-learn."""

import math

import gymnasium as gym
import numpy as np
import pytest

import tdlab
from tdlab.engine.agents import make_agent
from tdlab.engine.python_runner import Featurizer
from tdlab.streams import init_generator
from tdlab.errors import UserError
from tdlab.experiment.study import expand, validate
from tdlab.features import fourier, normalize, polynomial, rbf

from reference_car import ReferenceCar


def mountain_car_study(features, **changes):
    study = {
        "name": "mc-linear", "env": {"id": "MountainCar-v0", "max_episode_steps": 300},
        "features": features, "learner": {"kind": "linear", "alpha": 0.05, "gamma": 1.0},
        "exploration": {"epsilon": 0.0}, "episodes": 6, "seeds": 2, "seed": 3, "test_episodes": 2,
    }
    study.update(changes)
    return study


def agent_of(raw, seed_index=0, obs_dim=2, n_actions=3):
    _, configurations = expand(raw)
    return make_agent(0, seed_index, configurations[0], obs_dim, n_actions)


def features_of(agent, obs):
    x = np.zeros(agent.w.shape[1])
    Featurizer(agent)(np.asarray(obs, dtype=np.float64), x)
    return x


# ----------------------------------------------------------------------------- scaling


def test_bounds_maps_the_observation_space_onto_minus_one_one_and_clips():
    agent = agent_of(mountain_car_study({"kind": "polynomial", "order": 1}))
    # MountainCar: position [−1.2, 0.6], velocity [−0.07, 0.07]; exponents (0,0) (0,1) (1,0) (1,1).
    high = float(np.float32(0.6))  # the space's bounds are float32
    x = features_of(agent, [high, -float(np.float32(0.07)) / 2])
    assert np.allclose(x, [1.0, -0.5, 1.0, -0.5], rtol=0, atol=1e-15)
    centre = (float(np.float32(-1.2)) + high) / 2
    x = features_of(agent, [centre, 5.0])  # the centre of the position range; velocity far outside → clipped to 1
    assert np.allclose(x, [1.0, 1.0, 0.0, 0.0], rtol=0, atol=1e-15)


def test_bounds_from_the_study_replace_the_space_and_unbounded_dimensions_are_refused():
    raw = mountain_car_study({"kind": "polynomial", "order": 1,
                              "normalize": {"kind": "bounds", "low": [-1.0, -2.0], "high": [1.0, 2.0]}})
    assert np.allclose(features_of(agent_of(raw), [0.5, 1.0]), [1.0, 0.5, 0.5, 0.25])
    cartpole = {**mountain_car_study({"kind": "fourier", "order": 1}), "env": {"id": "CartPole-v1"}}
    with pytest.raises(UserError, match=r"features\.normalize: bounds needs finite bounds.*dimension\(s\) 1, 3"):
        tdlab.run(cartpole)
    with pytest.raises(UserError, match=r"features\.normalize\.low: the observations have 2 dimensions, got 3"):
        tdlab.run(mountain_car_study({"kind": "rbf", "normalize": {"kind": "bounds", "low": [0, 0, 0],
                                                                   "high": [1, 1, 1]}}))


@pytest.mark.parametrize("bad, message", [
    ({"kind": "fourier", "normalize": "standardize"}, "the Fourier basis is defined on"),
    ({"kind": "rbf", "normalize": "none"}, "rbf needs normalize: bounds"),
    ({"kind": "random_units", "normalize": {"kind": "bounds", "low": [0.0], "high": [0.0]}}, "need low < high"),
    ({"kind": "random_units", "normalize": {"kind": "bounds", "samples": 10}}, "only kind standardize draws"),
    ({"kind": "random_units", "normalize": {"kind": "standardize", "samples": 1}}, "samples"),
    ({"kind": "polynomial", "normalize": "scaled"}, "normalize"),
])
def test_a_normalisation_that_cannot_work_is_refused_naming_the_key(bad, message):
    with pytest.raises(Exception, match=message) as info:
        validate(mountain_car_study(bad))
    assert "normalize" in str(info.value)


def test_standardize_is_standard_scaler_on_observation_space_samples_from_the_init_stream():
    from sklearn.preprocessing import StandardScaler

    raw = mountain_car_study({"kind": "random_units", "normalize": {"kind": "standardize", "samples": 2000}})
    agent = agent_of(raw, seed_index=1)
    space = gym.make("MountainCar-v0").observation_space
    space._np_random = init_generator(3, 1)  # the agent's own initialisation stream
    samples = np.array([space.sample() for _ in range(2000)])
    assert np.array_equal(normalize.draw_samples(init_generator(3, 1), space.low, space.high, 2000), samples)
    scaler = StandardScaler().fit(samples)
    assert np.allclose(agent.dense.norm_shift, scaler.mean_, rtol=1e-13, atol=0)
    assert np.allclose(agent.dense.norm_scale, scaler.scale_, rtol=1e-13, atol=0)
    obs = np.array([-0.52, 0.013])
    s = np.zeros(2)
    normalize.apply(normalize.AFFINE, obs, agent.dense.norm_shift, agent.dense.norm_scale, s)
    assert np.allclose(s, scaler.transform(obs[None])[0], rtol=1e-13)
    # The random units are drawn after the samples: another agent's stream gives other units and scaling.
    other = agent_of(raw, seed_index=0)
    assert not np.array_equal(other.dense.norm_shift, agent.dense.norm_shift)


def test_random_units_with_the_rbf_sampler_factor_equal_scikit_learns_rbf_sampler():
    from sklearn.kernel_approximation import RBFSampler

    scales = [5.0, 2.0, 1.0, 0.5]
    raw = mountain_car_study({"kind": "random_units", "scales": scales, "units_per_scale": 100,
                              "rbf_sampler_scale": True, "normalize": "standardize"})
    agent = agent_of(raw)
    obs = np.array([-0.41, 0.021])
    scaled = (obs - agent.dense.norm_shift) / agent.dense.norm_scale
    parts = []
    for k, gamma in enumerate(scales):
        sampler = RBFSampler(gamma=gamma, n_components=100).fit(scaled[None])
        sampler.random_weights_ = agent.unit_W[100 * k:100 * (k + 1)].T.copy()
        sampler.random_offset_ = agent.unit_b[100 * k:100 * (k + 1)].copy()
        parts.append(sampler.transform(scaled[None])[0])
    assert np.allclose(features_of(agent, obs), np.concatenate(parts), rtol=0, atol=1e-14)
    plain = agent_of(mountain_car_study({**raw["features"], "rbf_sampler_scale": False}))
    assert np.allclose(features_of(plain, obs) * math.sqrt(2 / 100), features_of(agent, obs), atol=1e-15)


# ----------------------------------------------------------------------------- the families, by hand


def test_polynomial_features_are_the_products_of_powers_in_lexicographic_order():
    C = polynomial.exponents(2, 2)
    assert C.tolist() == [[0, 0], [0, 1], [0, 2], [1, 0], [1, 1], [1, 2], [2, 0], [2, 1], [2, 2]]
    x = np.zeros(9)
    polynomial.compute(np.array([0.5, -0.25]), np.ascontiguousarray(C.T), x)
    assert x.tolist() == [1.0, -0.25, 0.0625, 0.5, -0.125, 0.03125, 0.25, -0.0625, 0.015625]


def test_fourier_features_full_and_independent_coupling_by_hand():
    full = fourier.coefficients(1, 2, "full")
    assert full.tolist() == [[0, 0], [0, 1], [1, 0], [1, 1]]
    independent = fourier.coefficients(2, 2, "independent")
    assert independent.tolist() == [[0, 0], [1, 0], [2, 0], [0, 1], [0, 2]]
    assert fourier.coefficients(3, 4, "full").shape == (256, 4)
    assert fourier.coefficients(3, 4, "independent").shape == (13, 4)
    s = np.array([0.0, 0.5])  # u = (0.5, 0.75)
    x = np.zeros(4)
    fourier.compute(s, np.ascontiguousarray(full.T), x)
    assert np.allclose(x, [1.0, math.cos(0.75 * math.pi), math.cos(0.5 * math.pi), math.cos(1.25 * math.pi)],
                       rtol=0, atol=1e-15)
    x = np.zeros(5)
    fourier.compute(s, np.ascontiguousarray(independent.T), x)
    assert np.allclose(x, [1.0, math.cos(0.5 * math.pi), math.cos(math.pi), math.cos(0.75 * math.pi),
                           math.cos(1.5 * math.pi)], rtol=0, atol=1e-15)


def test_fourier_step_sizes_inverse_norm_by_hand_and_in_the_update():
    C = fourier.coefficients(1, 2, "full")
    assert np.allclose(fourier.step_size_scales(C), [1.0, 1.0, 1.0, 1 / math.sqrt(2)])
    raw = mountain_car_study({"kind": "fourier", "order": 2, "step_sizes": "inverse_norm"}, episodes=1, seeds=1,
                             test_episodes=0)
    agent = agent_of(raw)
    assert np.allclose(agent.dense.alpha_scale, fourier.step_size_scales(fourier.coefficients(2, 2, "full")))
    # The first update from w = 0: w_A = α δ α_i x_i(S) with δ = R = −1; compare the ratio of the two variants.
    equal = tdlab.run(dict(raw, features={"kind": "fourier", "order": 2}, episodes=1))
    scaled = tdlab.run(raw)
    assert not np.allclose(equal.learned["0/w"], scaled.learned["0/w"])


def test_rbf_features_on_a_grid_of_centres_by_hand():
    assert rbf.centres([3, 2]).tolist() == [[-1, -1], [-1, 1], [0, -1], [0, 1], [1, -1], [1, 1]]
    assert rbf.default_widths([3, 2, 1]).tolist() == [1.0, 2.0, 1.0]
    centres = rbf.centres([3, 2])
    widths = np.array([1.0, 2.0])
    s = np.array([0.5, 0.0])
    x = np.zeros(6)
    rbf.compute(s, np.ascontiguousarray(centres.T), widths, x)
    expected = [math.exp(-((0.5 - c0) ** 2 / 1.0 + (0.0 - c1) ** 2 / 4.0) / 2) for c0, c1 in centres]
    assert np.allclose(x, expected, rtol=1e-15, atol=0)
    agent = agent_of(mountain_car_study({"kind": "rbf", "centres": [3, 2], "width": [0.5, 1.0]}))
    x = features_of(agent, [(float(np.float32(-1.2)) + float(np.float32(0.6))) / 2, 0.07])  # s̃ = (0, 1)
    assert np.allclose(x, [math.exp(-((0 - c0) ** 2 / 0.25 + (1 - c1) ** 2) / 2) for c0, c1 in centres], atol=1e-15)


def test_too_many_features_are_refused_naming_the_key():
    with pytest.raises(UserError, match=r"features\.order: gives 1048576 features"):
        tdlab.run({**mountain_car_study({"kind": "polynomial", "order": 3}),
                   "env": {"id": "tdlab/CollisionAvoidance-v0", "rays": [-60, -30, 0, 30, 60, 90, 120, 150]}})


# ----------------------------------------------------------------------------- both engines


def numpy_features(study, agent, obs):
    """x(s) from the formulas of S&B §9.5, in plain numpy (independent of tdlab's compiled feature code)."""
    d, f = agent.dense, study.features
    s = (np.asarray(obs, float) - d.norm_shift) / d.norm_scale
    if f.normalize.kind == "bounds":
        s = np.clip(s, -1.0, 1.0)
    if f.kind == "polynomial":
        return np.prod(s[None, :] ** d.W, axis=1)
    if f.kind == "fourier":
        return np.cos(np.pi * d.W @ ((s + 1) / 2))
    if f.kind == "rbf":
        return np.exp(-0.5 * (((s[None, :] - d.W) / d.widths) ** 2).sum(axis=1))
    return np.cos(d.W @ s + d.b) * d.unit_scale


def reference_run(agent, study, python_path):
    """Q-learning (S&B §6.5) with ε = 0 on MountainCar, one agent, step by step.

    ``python_path``: on Gymnasium's own env, seeded as the python path seeds it;
    otherwise on tdlab's kernel with the agent's stream, as the compiled engine runs it.
    """
    from tdlab.streams import kernel_state
    from tdlab.learners import td

    w = np.zeros_like(agent.w)
    rng = kernel_state(study.seed, agent.seed_index)
    alpha_i = study.learner.alpha * (agent.dense.alpha_scale if agent.dense.alpha_scale is not None else 1.0)
    car = ReferenceCar(study, agent.seed_index, rng, python_path)
    lengths = []
    for _ in range(study.episodes):
        obs = car.reset()
        x = numpy_features(study, agent, obs)
        a = td.greedy(w @ x, rng)
        t = 0
        while True:
            obs, r, terminal, truncated = car.step(a)
            t += 1
            x2 = numpy_features(study, agent, obs)
            delta = r - w[a] @ x if terminal else r + study.learner.gamma * (w @ x2).max() - w[a] @ x
            w[a] += alpha_i * delta * x
            if terminal or truncated:
                break
            x = x2
            a = td.greedy(w @ x, rng)
        lengths.append(t)
    return w, lengths


@pytest.mark.parametrize("features", [
    {"kind": "polynomial", "order": 2},
    {"kind": "fourier", "order": 3, "coupling": "full", "step_sizes": "inverse_norm"},
    {"kind": "fourier", "order": 4, "coupling": "independent"},
    {"kind": "rbf", "centres": [6, 5]},
    {"kind": "random_units", "units_per_scale": 20, "rbf_sampler_scale": True,
     "normalize": {"kind": "standardize", "samples": 500}},
])
@pytest.mark.parametrize("engine", ["compiled", "python"])
def test_both_engines_equal_a_plain_numpy_transcription(features, engine):
    raw = mountain_car_study(features, episodes=4, test_episodes=0)
    results = tdlab.run(raw, engine=engine)
    assert results.run["engine"] == [engine]
    _, configurations = expand(raw)
    study = configurations[0].study
    for k in range(2):
        agent = make_agent(k, k, configurations[0], 2, 3)
        w, lengths = reference_run(agent, study, python_path=engine == "python")
        assert results.episodes.loc[results.episodes["agent"] == k, "length"].tolist() == lengths
        assert np.allclose(results.learned[f"{k}/w"], w, rtol=1e-9, atol=1e-9)
        assert np.abs(w).sum() > 0


def test_fourier_features_learn_mountain_car():
    raw = mountain_car_study({"kind": "fourier", "order": 3}, episodes=60, seeds=3, test_episodes=0,
                             env={"id": "MountainCar-v0", "max_episode_steps": 1000},
                             learner={"kind": "linear", "alpha": 0.02, "gamma": 1.0})
    lengths = tdlab.run(raw).episodes.groupby("agent")["length"]
    assert (lengths.apply(lambda v: v.iloc[-10:].mean()) < 400).all()  # the goal in well under the cap


def test_the_families_do_not_depend_on_threads_or_companions():
    import numba
    import pandas as pd

    raw = mountain_car_study({"kind": "rbf", "centres": 5}, seeds=3, episodes=3, cases=[
        {"label": "rbf"},
        {"label": "fourier", "features": {"kind": "fourier", "order": 2, "step_sizes": "inverse_norm"}},
        {"label": "units", "features": {"kind": "random_units", "units_per_scale": 10, "rbf_sampler_scale": True,
                                        "normalize": {"kind": "standardize", "samples": 300}}},
    ])
    threads = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = tdlab.run(raw)
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
        many = tdlab.run(raw)
    finally:
        numba.set_num_threads(threads)
    pd.testing.assert_frame_equal(one.episodes, many.episodes)
    alone = tdlab.run({**raw, "cases": [], "features": raw["cases"][2]["features"]})
    for seed in range(3):
        assert np.array_equal(alone.learned[f"{seed}/w"], one.learned[f"{6 + seed}/w"])
