"""Rendering the mountain car, and `tdlab render`: frames, videos, and refusals of bad input."""

from __future__ import annotations

import gymnasium as gym
import imageio.v2 as iio2
import imageio.v3 as iio
import numpy as np
import pytest
from typer.testing import CliRunner

import tdlab
from tdlab.agent import load_agent
from tdlab.cli import app
from tdlab.envs.mountain_car_rendering import YELLOW, MountainCarRenderer
from tdlab.envs.mountain_car import make_hills_params
from tdlab.video import write_video

runner = CliRunner()


def car_study(**changes) -> dict:
    study = {
        "name": "tiny-car",
        "env": {"id": "tdlab/MountainCarHills-v0", "max_episode_steps": 30},
        "features": {"kind": "bins", "bins": [10, 10], "low": [-1.2, -0.09], "high": [4.0, 0.09]},
        "learner": {"kind": "tabular", "alpha": 0.1, "gamma": 0.9},
        "exploration": {"epsilon": 0.5},
        "episodes": 5,
        "seeds": 1,
    }
    study.update(changes)
    return study


@pytest.fixture(scope="module")
def car_run(tmp_path_factory):
    directory = tmp_path_factory.mktemp("render") / "car-run"
    tdlab.run(car_study()).save(directory, plots=False)
    return directory


@pytest.fixture(scope="module")
def chain_run(tmp_path_factory):
    directory = tmp_path_factory.mktemp("render") / "chain-run"
    study = car_study(name="tiny-chain", env={"id": "tdlab/Chain-v0", "max_episode_steps": 20},
                      features={"kind": "discrete"})
    tdlab.run(study).save(directory, plots=False)
    return directory


def expected_frames(run_dir, agent: int, episodes: int, seed: int) -> int:
    """Σ (T_i + 1) over the greedy episodes, counted without rendering anything."""
    trained = load_agent(run_dir, agent)
    env = trained.make_env()
    total = sum(trained.run_episode(env, seed=seed + i)[1] + 1 for i in range(episodes))
    env.close()
    return total


@pytest.mark.parametrize("kwargs", [{}, {"terrain": "mountaincar"}], ids=["default-hills", "mountaincar"])
def test_frames_have_the_declared_size_and_follow_the_car(kwargs):
    env = gym.make("tdlab/MountainCarHills-v0", render_mode="rgb_array", **kwargs)
    env.reset(seed=0)
    first = env.render()
    assert first.shape == (400, 600, 3) and first.dtype == np.uint8
    assert (first == YELLOW).all(axis=2).any(), "the goal flag is drawn"
    start = float(env.unwrapped.state[0])
    for _ in range(25):
        env.step(2)
    assert abs(float(env.unwrapped.state[0]) - start) > 0.05
    later = env.render()
    assert later.shape == first.shape and later.dtype == np.uint8
    assert (later != first).any(axis=2).sum() > 100
    env.close()


def test_a_tall_terrain_is_scaled_to_fit():
    params = make_hills_params(terrain=[[0.0, 0.5, 0.6], [2.5, 3.0, 0.8]])  # a hill three units high
    renderer = MountainCarRenderer(params, "rgb_array", 30)
    assert renderer.sy < renderer.sx
    frame = renderer.draw(np.array([2.5, 0.0]))  # the car on the summit, under the flag
    flag_rows = np.nonzero((frame == YELLOW).all(axis=2).any(axis=1))[0]
    car_rows = np.nonzero((frame == 0).all(axis=2).any(axis=1))[0]
    assert flag_rows.size and flag_rows.min() > 0, "the flag is on the canvas"
    assert car_rows.min() > 0
    renderer.close()


def test_human_mode_opens_a_window_headless(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    env = gym.make("tdlab/MountainCarHills-v0", render_mode="human")
    env.reset(seed=0)
    for _ in range(3):
        env.step(1)
    assert env.render() is None
    env.close()


def test_render_writes_one_gif_frame_per_step_plus_the_reset_frame(car_run, tmp_path):
    gif = tmp_path / "car.gif"
    result = runner.invoke(app, ["render", str(car_run), "--agent", "0", "--episodes", "2", "--seed", "4",
                                 "--out", str(gif), "--fps", "20"])
    assert result.exit_code == 0, result.output
    frames = iio.imread(gif, index=None)
    n = expected_frames(car_run, 0, 2, 4)
    assert frames.shape == (n, 400, 600, 3)
    assert str(gif) in result.output and f"{n} frames" in result.output
    assert "-30" in result.output  # the returns are printed (30 steps of −1, the goal is far)
    assert iio.immeta(gif)["loop"] == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["car.gif"], "no temporary file is left"


def test_render_writes_an_mp4(car_run, tmp_path):
    mp4 = tmp_path / "car.mp4"
    result = runner.invoke(app, ["render", str(car_run), "--agent", "0", "--out", str(mp4)])
    assert result.exit_code == 0, result.output
    reader = iio2.get_reader(mp4, format="FFMPEG")
    assert reader.count_frames() == expected_frames(car_run, 0, 1, 0)
    assert reader.get_meta_data()["size"] == (600, 400)
    reader.close()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["car.mp4"]
    written = mp4.read_bytes()
    again = runner.invoke(app, ["render", str(car_run), "--agent", "0", "--out", str(mp4)])
    assert again.exit_code == 2 and "--force" in again.output
    assert mp4.read_bytes() == written  # the existing video is left alone
    forced = runner.invoke(app, ["render", str(car_run), "--agent", "0", "--out", str(mp4), "--force"])
    assert forced.exit_code == 0, forced.output


def test_render_window_shows_the_episodes(car_run, monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    result = runner.invoke(app, ["render", str(car_run), "--agent", "0", "--window", "--fps", "1000"])
    assert result.exit_code == 0, result.output
    assert "-30" in result.output


def test_write_video_refuses_an_unknown_extension_before_writing(tmp_path):
    with pytest.raises(tdlab.UserError, match=r"'\.avi'"):
        write_video([np.zeros((4, 6, 3), np.uint8)], tmp_path / "x.avi", 10)
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize("case, named", [
    ("not-a-run", "not a tdlab run folder"),
    ("agent", "--agent: 7"),
    ("extension", "'.avi'"),
    ("no-extension", "no extension"),
    ("no-out", "--window"),
    ("gif-fps", "--fps: 60"),
    ("bad-fps", "--fps"),
    ("no-rgb", "tdlab/Chain-v0"),
])
def test_render_refuses_bad_input(case, named, car_run, chain_run, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    args = {
        "not-a-run": [str(out), "--agent", "0", "--out", str(out / "v.gif")],
        "agent": [str(car_run), "--agent", "7", "--out", str(out / "v.gif")],
        "extension": [str(car_run), "--agent", "0", "--out", str(out / "v.avi")],
        "no-extension": [str(car_run), "--agent", "0", "--out", str(out / "video")],
        "no-out": [str(car_run), "--agent", "0"],
        "gif-fps": [str(car_run), "--agent", "0", "--out", str(out / "v.gif"), "--fps", "60"],
        "bad-fps": [str(car_run), "--agent", "0", "--out", str(out / "v.mp4"), "--fps", "0"],
        "no-rgb": [str(chain_run), "--agent", "0", "--out", str(out / "v.gif")],
    }[case]
    result = runner.invoke(app, ["render", *args])
    assert result.exit_code == 2, result.output
    assert named in result.output
    assert "Traceback" not in result.output
    assert not any(out.iterdir()), "nothing is written"
