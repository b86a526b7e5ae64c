"""Shared fixtures: small studies that run in a fraction of a second once compiled."""

from __future__ import annotations

import copy

import pytest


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
