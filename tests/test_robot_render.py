"""Rendering the collision-avoidance robot: frames, the checker's render checks, and `tdlab render`."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import imageio.v3 as iio
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from typer.testing import CliRunner

import tdlab
from tdlab.agent import load_agent
from tdlab.cli import app
from tdlab.envs import robot
from tdlab.envs.arena import load_arena
from tdlab.envs.robot_rendering import (BACKGROUND, CAR, CAR_FRONT, TARGET, WALL, RobotRenderer,
                                        ray_colour)

ENV_ID = "tdlab/CollisionAvoidance-v0"
runner = CliRunner()


def robot_study() -> dict:
    return {
        "name": "tiny-robot",
        "env": {"id": ENV_ID, "max_episode_steps": 40},
        "features": {"kind": "bins", "preset": "thesis"},
        "learner": {"kind": "tabular", "alpha": 0.1, "gamma": 0.8},
        "exploration": {"epsilon": 0.1},
        "episodes": 5,
        "seeds": 1,
    }


@pytest.fixture(scope="module")
def robot_run(tmp_path_factory):
    directory = tmp_path_factory.mktemp("render") / "robot-run"
    tdlab.run(robot_study()).save(directory, plots=False)
    return directory


@pytest.fixture
def env():
    env = gym.make(ENV_ID, render_mode="rgb_array")
    yield env
    env.close()


def near(frame, x: float, y: float, colour, radius: int = 1) -> bool:
    """Whether some pixel within ``radius`` of ``(x, y)`` has ``colour``."""
    i, j = int(round(y)), int(round(x))
    patch = frame[max(i - radius, 0):i + radius + 1, max(j - radius, 0):j + radius + 1]
    return bool((patch == colour).all(axis=2).any())


def test_frames_are_the_arena_in_pixels_and_follow_the_car(env):
    env.reset(seed=0)
    first = env.render()
    assert first.shape == (600, 800, 3) and first.dtype == np.uint8
    assert first.flags["C_CONTIGUOUS"]
    start = env.unwrapped.state.copy()
    for action in (1, 1, 0, 0):
        env.step(action)
    assert not np.allclose(env.unwrapped.state, start)
    later = env.render()
    assert later.shape == first.shape and later.dtype == np.uint8
    assert (later != first).any(axis=2).sum() > 100
    env.reset(seed=1)
    assert np.array_equal(env.render(), first), "the start pose is drawn the same way every time"


def test_walls_target_and_background_have_their_colours(env):
    env.reset(seed=0)
    frame = env.render()
    arena = env.unwrapped.map
    x, y, w, h = arena.walls[4]  # the central block's top edge, [200, 200, 400, 5]
    assert (frame[int(y):int(y + h), int(x):int(x + w)] == WALL).all()
    tx, ty, tw, th = arena.target
    assert (frame[int(ty + th) - 5, int(tx + tw) - 5] == TARGET).all()
    assert (frame[int(ty + th / 2), int(tx + tw / 2)] == TARGET).all()
    assert TARGET != BACKGROUND and TARGET[1] > TARGET[0] and TARGET[1] > TARGET[2], "a green zone"
    px, py = arena.target_point
    assert not (frame[int(py), int(px)] == TARGET).all(), "the target point is marked"
    assert (frame[300, 400] == BACKGROUND).all()  # inside the central block, never visited
    assert (frame[100, 400] == BACKGROUND).all()


@pytest.mark.parametrize("pose", [(700.0, 500.0, 0.0), (400.0, 100.0, 37.0), (120.0, 450.0, -120.0)])
def test_every_ray_is_drawn_as_long_as_the_kernel_measures_it(pose):
    arena = load_arena()
    params = robot.make_params(arena, rays=(-60.0, -20.0, 0.0, 45.0, 90.0))
    renderer = RobotRenderer(arena, params, "rgb_array")
    state = np.array(pose)
    frame = renderer.draw(state)
    obs = np.zeros(len(renderer.rays) + 2)
    robot.observe(params, state, obs)
    x, y, heading = pose
    half_diagonal = math.hypot(*arena.car) / 2
    for i, (offset, (end_x, end_y, distance)) in enumerate(zip(renderer.rays, renderer.ray_ends(state))):
        assert distance == pytest.approx(obs[i], abs=1e-3), "the drawn ray is the observed one"
        theta = math.radians(heading + offset)
        assert (end_x, end_y) == pytest.approx((x - distance * math.sin(theta), y - distance * math.cos(theta)))
        colour = ray_colour(distance)
        assert near(frame, end_x, end_y, colour, radius=2), f"ray {i} has a dot at its end"
        for d in np.arange(half_diagonal + 2, distance - 6, 5.0):  # outside the car, before the end dot
            px, py = x - d * math.sin(theta), y - d * math.cos(theta)
            assert near(frame, px, py, colour), f"ray {i} at {d:.0f} px has its colour"
        assert colour != BACKGROUND
    renderer.close()


def test_ray_colours_follow_the_distance():
    assert ray_colour(40.0) != ray_colour(150.0) != ray_colour(250.0) != ray_colour(40.0)
    assert ray_colour(99.9) == ray_colour(0.0) and ray_colour(100.0) == ray_colour(199.9)
    assert ray_colour(200.0) == ray_colour(300.0)


@pytest.mark.parametrize("heading, front", [(0.0, (0, -1)), (90.0, (-1, 0)), (-90.0, (1, 0)), (180.0, (0, 1))])
def test_the_car_is_rotated_by_its_heading_and_shows_its_front(heading, front):
    arena = load_arena()
    params = robot.make_params(arena, rays=(180.0,))  # one ray, out of the back, away from the mark
    renderer = RobotRenderer(arena, params, "rgb_array")
    x, y = 400.0, 100.0
    frame = renderer.draw(np.array([x, y, heading]))
    fx, fy = front
    assert (frame[int(y + 10 * fy), int(x + 10 * fx)] == CAR_FRONT).all(), "the mark is on the front"
    assert (frame[int(y - 12 * fy - 8 * fx), int(x - 12 * fx - 8 * fy)] == CAR).all(), "the back is plain"
    rotated = renderer.draw(np.array([x, y, heading + 45.0]))
    # A 35 × 35 square turned by 45° reaches 24.7 px from its centre along the axes.
    assert (rotated[int(y), int(x + 22)] == CAR).all() and (rotated[int(y + 22), int(x)] == CAR).all()
    assert not (frame[int(y), int(x + 22)] == CAR).all()
    renderer.close()


def test_human_mode_opens_a_window_headless(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    env = gym.make(ENV_ID, render_mode="human")
    env.reset(seed=0)
    for _ in range(3):
        env.step(1)
    assert env.render() is None
    env.close()
    env.reset(seed=0)  # drawing again after close reopens the window
    env.close()


def test_the_env_checker_passes_with_rendering(env, monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")  # the checker also makes the env in human mode
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert not [str(w.message) for w in caught if "render" in str(w.message).lower()]


def test_renderer_refuses_an_unknown_mode():
    arena = load_arena()
    with pytest.raises(ValueError, match="ansi"):
        RobotRenderer(arena, robot.make_params(arena), "ansi")


def test_render_writes_a_gif_of_a_trained_robot(robot_run, tmp_path):
    gif = tmp_path / "robot.gif"
    result = runner.invoke(app, ["render", str(robot_run), "--agent", "0", "--episodes", "2", "--seed", "3",
                                 "--out", str(gif)])
    assert result.exit_code == 0, result.output
    trained = load_agent(robot_run, 0)
    plain = trained.make_env()
    steps = [trained.run_episode(plain, seed=3 + i)[1] for i in range(2)]
    plain.close()
    n = sum(t + 1 for t in steps)  # T + 1 frames per episode: after reset, then after every step
    frames = iio.imread(gif, index=None)
    assert frames.shape == (n, 600, 800, 3)
    assert f"{n} frames" in result.output
    assert all(1 <= t <= 40 for t in steps)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["robot.gif"]
