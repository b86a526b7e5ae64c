"""The robot's start region: a random start pose per episode, so the greedy test phase tests a policy."""

import numpy as np
import pytest

import tdlab
from tdlab.envs import robot
from tdlab.envs.robot import CollisionAvoidanceEnv
from tdlab.errors import UserError

REGION = {"x": [600, 760], "y": [420, 560], "heading": [-30, 30]}
STUDY = {
    "name": "robot-region",
    "env": {"id": "tdlab/CollisionAvoidance-v0", "max_episode_steps": 200, "start_region": REGION},
    "features": {"kind": "bins", "preset": "thesis"},
    "learner": {"kind": "tabular", "alpha": 0.1, "gamma": 0.8},
    "exploration": {"epsilon": 0.1},
    "episodes": 30, "seeds": 2, "test_episodes": 12,
}


def test_starts_are_drawn_inside_the_region_clear_of_walls():
    params = robot.make_params(None, start_region=REGION)
    rng = np.array([1, 2, 3, 4], dtype=np.uint64)
    state = np.zeros(3)
    poses = []
    for _ in range(300):
        robot.reset(params, state, rng)
        poses.append(state.copy())
        assert robot.contact(params, state[0], state[1]) == robot.FREE
    poses = np.array(poses)
    assert (poses[:, 0] >= 600).all() and (poses[:, 0] <= 760).all()
    assert (poses[:, 1] >= 420).all() and (poses[:, 1] <= 560).all()
    assert (np.abs(poses[:, 2]) <= 30).all()
    assert poses[:, 0].std() > 30 and poses[:, 2].std() > 10  # spread over the region, not one point


def test_without_a_region_the_thesis_start_stays():
    params = robot.make_params(None)
    state = np.zeros(3)
    robot.reset(params, state, np.array([1, 2, 3, 4], dtype=np.uint64))
    assert tuple(state) == (700.0, 500.0, 0.0)


@pytest.mark.parametrize("engine", ["compiled", "python"])
def test_greedy_test_episodes_start_apart_and_repeat_per_seed(engine):
    first = tdlab.run(STUDY, engine=engine)
    test = first.episodes[first.episodes["phase"] == "test"]
    assert test.groupby("agent")["length"].nunique().max() > 1  # different starts, different episodes
    again = tdlab.run(STUDY, engine=engine)
    assert first.episodes["return"].equals(again.episodes["return"])


def test_the_gymnasium_env_draws_its_start_from_its_seed():
    env = CollisionAvoidanceEnv(start_region=REGION)
    a = [env.reset(seed=s)[0].tolist() for s in (1, 2, 1)]
    assert a[0] == a[2] and a[0] != a[1]


@pytest.mark.parametrize("region, key", [
    ({"x": [595, 610], "y": [220, 380]}, "start_region"),  # always on the block's east wall
    ({"x": [700, 600], "y": [420, 560]}, "start_region.x"),
    ({"x": [600, 760]}, "start_region"),
    ({"x": [600, 760], "y": [420, 560], "z": [0, 1]}, "start_region"),
    ({"x": [600, 9000], "y": [420, 560]}, "start_region.x"),
])
def test_bad_regions_are_refused_naming_the_key(region, key):
    with pytest.raises(UserError, match=f"env.{key}"):
        robot.make_params(None, start_region=region)
