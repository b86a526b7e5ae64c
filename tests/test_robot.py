"""Study 4: the robot's arena, rays, collisions and arrivals, thesis state, metrics, schedules."""

import json
import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import tdlab
from tdlab.envs import robot
from tdlab.envs.arena import load_arena
from tdlab.errors import UserError
from tdlab.exploration.schedules import DECREASING, encode, epsilon_at
from tdlab.experiment.study import expand, read_study
from tdlab.features.bins import bin_index, thesis_grid
from tdlab.results.tables import arrival_metrics

OPEN = {"arena": {"width": 1000, "height": 1000}, "walls": [], "target": [900, 900, 50, 50],
        "target_point": [925, 925], "start": {"x": 500, "y": 500, "heading": 0}, "car": {"width": 35, "height": 35}}


def params_for(map_data, **kwargs):
    return robot.make_params(load_arena(map_data), **kwargs)


def test_rays_against_hand_computed_geometry():
    walls = dict(OPEN, walls=[[400, 100, 200, 10], [700, 0, 10, 1000]])
    p = params_for(walls)
    # Straight up from (500, 500): the wall's bottom edge is y = 110, 390 px away — beyond the range.
    assert robot.ray_distance(p, 500, 500, 0.0) == 300.0
    # From (500, 300): the wall spans y ∈ [100, 110); samples every 4 px: 192 → y = 108 is the first inside.
    assert robot.ray_distance(p, 500, 300, 0.0) == 192.0
    # To the right (heading −90°): the wall at x ∈ [700, 710): from x = 500 the first sample inside is 200.
    assert robot.ray_distance(p, 500, 500, -90.0) == 200.0
    # At −45° from (500, 500): x = 500 + d/√2 reaches 700 at d = 282.8 → the sample at 284.
    assert robot.ray_distance(p, 500, 500, -45.0) == 284.0
    # Left (+90°) there is nothing within 300 px; the arena's edge counts as a wall.
    assert robot.ray_distance(p, 500, 500, 90.0) == 300.0
    assert robot.ray_distance(p, 100, 500, 90.0) == 104.0  # x < 0 from d = 104 (100 − 104 < 0)


def test_observation_layout_distance_and_angle():
    p = params_for(OPEN)
    state, obs = np.array([500.0, 500.0, 0.0]), np.zeros(5)
    robot.observe(p, state, obs)
    assert obs[3] == pytest.approx(math.hypot(425, 425), rel=1e-6)
    # (dx, dy) = car − target point = (−425, −425): atan2(dx, dy) = −135°.
    assert obs[4] == pytest.approx(-135.0)
    state = np.array([925.0 + 100.0, 925.0 + 100 * math.sqrt(3), 0.0])
    robot.observe(p, state, obs)
    assert obs[4] == pytest.approx(30.0, abs=1e-4)


def test_motion_turns_then_moves_along_minus_sin_minus_cos():
    p = params_for(OPEN)
    state = np.array([500.0, 500.0, 0.0])
    assert robot.step(p, state, 0) == (pytest.approx(-0.1), False)
    assert state == pytest.approx([500.0, 495.0, 0.0])
    robot.step(p, state, 1)  # left: heading +10°, then move
    assert state[2] == 10.0
    assert state[:2] == pytest.approx([500.0 - 5 * math.sin(math.radians(10)), 495.0 - 5 * math.cos(math.radians(10))])
    robot.step(p, state, 2)
    robot.step(p, state, 2)
    assert state[2] == -10.0


def test_collision_and_arrival_at_the_edges():
    p = params_for(dict(OPEN, walls=[[400, 300, 200, 10]]))
    # The car's top edge is y − 17.5; the wall's bottom edge is y = 310.  Touching is no collision.
    state = np.array([500.0, 332.5, 0.0])  # after a step up: top edge at 327.5 − 17.5 = 310 → touching
    reward, terminated = robot.step(p, state, 0)
    assert (reward, terminated) == (pytest.approx(-0.1), False)
    reward, terminated = robot.step(p, state, 0)  # now overlapping by 5 px
    assert (reward, terminated) == (-10.0, True)
    # Arrival: the target zone [900, 950) — the car's right edge reaching past x = 900.
    p = params_for(dict(OPEN, start={"x": 500, "y": 925, "heading": -90}))
    state = np.array([877.5, 925.0, -90.0])  # right edge at 895 → after a step 900: touching, not inside
    assert robot.step(p, state, 0) == (pytest.approx(-0.1), False)
    assert robot.step(p, state, 0) == (10.0, True)
    # Leaving the arena is a collision.
    state = np.array([20.0, 500.0, 90.0])
    assert robot.step(p, state, 0) == (-10.0, True)


def test_thesis_discretisation_at_its_thresholds():
    grid = thesis_grid(3)
    low, high, count = (np.array(grid[k], dtype=float) for k in ("low", "high", "bins"))
    count = count.astype(np.int64)

    def levels(obs):
        index = bin_index(np.array(obs, dtype=float), low, high, count)
        return list(np.unravel_index(index, tuple(count)))

    assert levels([0, 99.99, 100, 500, 44.99]) == [0, 0, 1, 4, 0]
    assert levels([199.99, 200, 299.99, 99.99, 45.0]) == [1, 2, 2, 0, 1]
    assert levels([300, 300, 300, 100, 180]) == [2, 2, 2, 1, 1]
    assert levels([0, 0, 0, 199.99, -179]) == [0, 0, 0, 1, 0]
    assert levels([0, 0, 0, 200, 0]) == [0, 0, 0, 2, 0]
    assert levels([0, 0, 0, 300, 0]) == [0, 0, 0, 3, 0]
    assert levels([0, 0, 0, 399.99, 0]) == [0, 0, 0, 3, 0]
    assert levels([0, 0, 0, 400, 0]) == [0, 0, 0, 4, 0]
    assert list(count) == [3, 3, 3, 5, 2]
    study, _ = expand(read_study("robot-collision-avoidance"))
    assert study.features.bins == [3, 3, 3, 5, 2]
    five_rays, _ = expand(dict(read_study("robot-collision-avoidance"), env={
        "id": "tdlab/CollisionAvoidance-v0", "rays": [-90, -45, 0, 45, 90]}))
    assert five_rays.features.bins == [3, 3, 3, 3, 3, 5, 2]


def test_default_map_is_the_thesis_arena_and_the_env_passes_the_checker():
    arena = load_arena()
    assert (arena.width, arena.height) == (800, 600) and arena.start == (700, 500, 0)
    assert arena.target == (10, 10, 190, 190) and arena.car == (35, 35) and len(arena.walls) == 8
    env = gym.make("tdlab/CollisionAvoidance-v0").unwrapped
    check_env(env, skip_render_check=True)
    obs, _ = env.reset()
    assert obs.shape == (5,) and obs[1] == 300.0


@pytest.mark.parametrize("change, named", [
    ({"walls": [[10, 10, 0, 5]]}, "walls.0"),
    ({"walls": [[490, 490, 20, 20]]}, "overlaps wall 0"),
    ({"start": {"x": 10, "y": 500, "heading": 0}}, "not inside the arena"),
    ({"target": [900, 900, 200, 200]}, "target"),
    ({"start": {"x": 500, "y": 500, "heading": float("nan")}}, "start.heading"),
    ({"car": {"width": -3, "height": 35}}, "car"),
    ({"doors": []}, "doors"),
])
def test_map_errors_name_the_value(tmp_path, change, named):
    path = tmp_path / "map.json"
    path.write_text(json.dumps(dict(OPEN, **change)))
    with pytest.raises(UserError, match=named):
        load_arena(path)


def test_missing_map_file_and_bad_sensors(tmp_path):
    with pytest.raises(UserError, match="no map file found"):
        load_arena(tmp_path / "nowhere.yaml")
    with pytest.raises(UserError, match="rays"):
        robot.make_params(rays=[0, float("inf")])
    with pytest.raises(UserError, match="ray_range"):
        robot.make_params(ray_range=float("nan"))


def test_a_map_file_given_in_the_study(tmp_path):
    path = tmp_path / "arena.yaml"
    import yaml

    path.write_text(yaml.safe_dump(OPEN))
    study = dict(read_study("robot-collision-avoidance"), episodes=20, seeds=1, test_episodes=2)
    study["env"] = {"id": "tdlab/CollisionAvoidance-v0", "map": str(path), "max_episode_steps": 50}
    results = tdlab.run(study)
    assert (results.episodes["length"] <= 50).all()


def test_arrival_metrics():
    s = np.array([0, 0, 0, 1, 0, 1, 1, 0, 0, 1], dtype=bool)
    rate, before, adjusted = arrival_metrics(s, 10)
    assert rate == 0.4 and before == 3 and adjusted == pytest.approx(4 / 7)
    assert arrival_metrics(np.zeros(5, dtype=bool), 5) == (0.0, 5, 0.0)


def test_decreasing_schedules_for_epsilon_and_alpha():
    from tdlab.experiment.config import DecreasingSchedule

    kind, params = encode(DecreasingSchedule(kind="decreasing", value=0.1), 3000)
    assert kind == DECREASING
    assert epsilon_at(kind, params, 0) == 0.1
    assert epsilon_at(kind, params, 2) == pytest.approx(0.1 * (1 - 1 / 3000) ** 2)
    study = dict(read_study("robot-collision-avoidance"), episodes=6, seeds=1, test_episodes=1)
    study["exploration"] = {"epsilon": {"kind": "decreasing", "value": 0.1}}
    study["learner"] = {"kind": "tabular", "alpha": {"kind": "decreasing", "value": 0.015, "n": 4}, "gamma": 0.8}
    results = tdlab.run(study)
    train = results.episodes[results.episodes["phase"] == "train"]
    assert np.allclose(train["epsilon"], [0.1 * (5 / 6) ** k for k in range(6)])


def test_robot_run_reports_success_metrics():
    results = tdlab.run("robot-collision-avoidance", seeds=2, episodes=300, test_episodes=5)
    row = results.summary.iloc[0]
    for column in ("train_success_rate", "episodes_before_first_arrival", "adjusted_success_rate",
                   "test_success_rate_mean"):
        assert column in results.summary.columns
    train = results.episodes[results.episodes["phase"] == "train"]
    assert row["train_success_rate"] == pytest.approx(train.groupby("agent")["success"].mean().mean())
    # A success ends with +10, a collision with −10.
    assert ((train["return"] > 0) <= train["success"]).all()


def test_the_exported_robot_policy_chooses_what_the_trained_agent_chooses(tmp_path):
    from tdlab.agent import load_agent
    from tdlab.export import export_policy
    from tdlab.runtime import Policy

    run = tmp_path / "run"
    tdlab.run("robot-collision-avoidance", seeds=1, episodes=200, test_episodes=0).save(run, plots=False)
    export_policy(run, 0, tmp_path / "policy.json")
    policy = Policy.load(tmp_path / "policy.json")
    agent = load_agent(run, 0)
    assert policy.action_names == ["forward", "left", "right"]
    rng = np.random.default_rng(1)
    observations = np.column_stack([rng.choice([0, 4, 96, 100, 104, 196, 200, 204, 296, 300], size=(3000, 3)),
                                    rng.uniform(0, 1000, 3000), rng.uniform(-180, 180, 3000)]).astype(np.float32)
    for obs in observations:
        assert policy.act([float(v) for v in obs]) == agent.act(obs)
    # And along the trained agent's own greedy path through the arena.
    env = agent.make_env()
    obs, _ = env.reset()
    for _ in range(200):
        assert policy.act([float(v) for v in obs]) == agent.act(obs)
        obs, _, terminated, truncated, _ = env.step(agent.act(obs))
        if terminated or truncated:
            break


@pytest.mark.parametrize("assignment, named", [
    ("env.map=/no/such/map.yaml", "no map file found"),
    ("env.rays=[0, .inf]", "env.rays.1"),
    ("env.ray_range=.nan", "env.ray_range"),
])
def test_bad_robot_settings_exit_2_and_write_nothing(tmp_path, assignment, named):
    from typer.testing import CliRunner

    from tdlab.cli import app

    out = tmp_path / "run"
    result = CliRunner().invoke(app, ["run", "robot-collision-avoidance", "--out", str(out), "--set", assignment])
    assert result.exit_code == 2, result.output
    assert named in result.output and "Traceback" not in result.output
    assert not out.exists()


def test_pruned_rays_equal_plain_sampling():
    """Skipping walls a ray cannot meet never changes a reading: compare with sampling every point."""
    p = robot.make_params()

    def sampled(x, y, angle):
        theta = math.radians(angle)
        dx, dy = -math.sin(theta), -math.cos(theta)
        for k in range(1, 76):
            if robot.blocked(p, x + 4.0 * k * dx, y + 4.0 * k * dy):
                return 4.0 * k
        return 300.0

    rng = np.random.default_rng(5)
    for x, y, angle in zip(rng.uniform(0, 800, 3000), rng.uniform(0, 600, 3000), rng.uniform(-180, 180, 3000)):
        assert robot.ray_distance(p, x, y, angle) == sampled(x, y, angle)
