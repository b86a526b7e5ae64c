"""Shared fixtures: small studies that run in a fraction of a second once compiled."""

from __future__ import annotations

import copy
import os

import pytest
from hypothesis import HealthCheck, settings

# Hypothesis profiles for the property tests (generated studies, `--set` values, map, policy and episode files).
# Every profile is derandomised: a run draws the same examples each time, so the suite never flakes.
#   dev       the README's test command: a short fixed set, so the command stays within minutes;
#   ci        what CI runs (.ci/run sets HYPOTHESIS_PROFILE=ci): three times as many;
#   thorough  fresh random examples, thirty times as many, for hunting (not derandomised).
_QUIET = [HealthCheck.too_slow, HealthCheck.data_too_large]
settings.register_profile("dev", max_examples=10, deadline=None, derandomize=True, print_blob=True,
                          suppress_health_check=_QUIET)
settings.register_profile("ci", max_examples=30, deadline=None, derandomize=True, print_blob=True,
                          suppress_health_check=_QUIET)
settings.register_profile("thorough", max_examples=300, deadline=None, suppress_health_check=_QUIET)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "dev"))


def pytest_collection_modifyitems(config, items):
    """Every test of a real Ray cluster (the ``ray_instance`` fixture) is CI's (marker ``ci``, see pyproject.toml).

    Ray's start and its workers' imports cost more than the rest of such a
    test, and a mock of Ray would test nothing of it: these tests run in CI's
    second command, one process sharing one cluster.
    """
    for item in items:
        if "ray_instance" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.ci)


def tiny_linear_study(**changes) -> dict:
    """A small Study-1-like study: linear Q-learning on CartPole-v1 capped at 50 steps."""
    study = {
        "name": "tiny",
        "env": {"id": "CartPole-v1", "max_episode_steps": 50},
        "features": {"kind": "random_units", "scales": [2.0, 0.5], "units_per_scale": 20, "activation": "cos"},
        "learner": {"kind": "linear", "rule": "q_learning", "alpha": 0.005, "gamma": 0.99},
        "exploration": {"epsilon": {"kind": "exponential", "init": 0.1, "factor": 0.95, "min": 0.01}},
        "episodes": 30,
        "seeds": 3,
        "seed": 7,
        "test_episodes": 3,
        "grid": {"learner.alpha": [0.001, 0.005]},
    }
    study.update(copy.deepcopy(changes))
    return study


@pytest.fixture
def tiny_study() -> dict:
    return tiny_linear_study()


@pytest.fixture(scope="session")
def ray_instance():
    """One real local Ray instance (2 CPUs) for the whole session, shut down at its end.

    tdlab's Ray executor uses a Ray that is already initialised as it is, so
    every Ray test shares this one instead of starting its own.
    """
    import logging
    import os
    import shutil
    import tempfile

    import ray  # installed by the test extra

    # Ray's session files (sockets, logs) in a folder of our own, removed at the end; short, since
    # a Unix socket's path must stay under ~100 characters.
    temp_dir = tempfile.mkdtemp(prefix="tdlab-ray-")
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no reports from a test run
    ray.init(num_cpus=2, include_dashboard=False, logging_level=logging.ERROR, log_to_driver=False,
             _temp_dir=temp_dir)
    try:
        yield ray
    finally:
        ray.shutdown()
        shutil.rmtree(temp_dir, ignore_errors=True)
