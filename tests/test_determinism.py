"""Results are a function of the study alone: not of threads, reruns or companions."""

import numba
import numpy as np
import pandas as pd

import tdlab

from conftest import tiny_linear_study


def test_rerun_gives_an_identical_episodes_table(tiny_study):
    a = tdlab.run(tiny_study).episodes
    b = tdlab.run(tiny_study).episodes
    pd.testing.assert_frame_equal(a, b)


def test_thread_count_does_not_change_results(tiny_study):
    threads = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = tdlab.run(tiny_study).episodes
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
        many = tdlab.run(tiny_study).episodes
    finally:
        numba.set_num_threads(threads)
    pd.testing.assert_frame_equal(one, many)


def test_a_configuration_gives_the_same_result_alone_or_in_a_sweep():
    sweep = tdlab.run(tiny_linear_study(grid={"learner.alpha": [0.001, 0.005, 0.02]})).episodes
    alone = tdlab.run(tiny_linear_study(grid={}, learner={"kind": "linear", "alpha": 0.005, "gamma": 0.99})).episodes
    mine = sweep[sweep["learner.alpha"] == 0.005].sort_values(["seed", "phase", "episode"])
    alone = alone.sort_values(["seed", "phase", "episode"])
    assert np.array_equal(mine["return"].to_numpy(), alone["return"].to_numpy())


def test_different_root_seeds_give_different_runs(tiny_study):
    a = tdlab.run(tiny_study).episodes["return"].to_numpy()
    b = tdlab.run(tiny_study, seed=8).episodes["return"].to_numpy()
    assert not np.array_equal(a, b)
