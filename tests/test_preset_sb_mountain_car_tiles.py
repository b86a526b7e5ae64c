"""sb-mountain-car-tiles: S&B Example 10.1 as a preset; steps per episode on a log axis; one run's cost-to-go."""

import numpy as np
import pytest

import tdlab
from tdlab.agent import trained_agent
from tdlab.engine.agents import observation_bounds
from tdlab.experiment.study import expand, read_study
from tdlab.plots.cost_to_go import cost_to_go, snapshot_surfaces
from tdlab.plots.steps_per_episode import draw_steps_per_episode, steps_curves
from tdlab.plots.style import subplots

SMALL = {"seeds": 2, "episodes": 6, "snapshots": [1, "end"], "env.max_episode_steps": 3000}


@pytest.mark.parametrize("name", ["sb-mountain-car-tiles", "sb-mountain-car-tiles-cost-to-go"])
def test_the_presets_are_the_books_set_up(name):
    study, configurations = expand(read_study(name))
    for c in configurations:
        s = c.study
        assert s.env.id == "MountainCar-v0" and s.env.max_episode_steps >= 10_000  # no 200-step limit
        f = s.features
        assert (f.kind, f.tilings, f.tiles, f.iht_size, list(f.low), list(f.high)) == \
            ("tiles", 8, 8, 4096, [-1.2, -0.07], [0.5, 0.07])  # the book's tiles3 scaling: 8 / (0.5 + 1.2)
        assert (s.learner.kind, s.learner.rule, s.learner.gamma, s.exploration.epsilon.value) == \
            ("linear", "sarsa", 1.0, 0.0)
    if name == "sb-mountain-car-tiles":  # Figure 10.2: three step sizes, 500 episodes, 100 runs
        assert [c.study.learner.alpha * 8 for c in configurations] == pytest.approx([0.1, 0.2, 0.5])
        assert study.episodes == 500 and study.seeds == 100 and not study.snapshots
    else:  # Figure 10.1: one run, its cost-to-go after episodes 1, 12, 104, 1000, 9000
        assert len(configurations) == 1 and study.seeds == 1 and study.episodes == 9000
        assert study.snapshots == [1, 12, 104, 1000, 9000]


def test_the_one_run_preset_draws_its_snapshots_at_reduced_size(tmp_path):
    results = tdlab.run("sb-mountain-car-tiles-cost-to-go",
                        set={"episodes": 20, "snapshots": [1, 12, "end"], "env.max_episode_steps": 5000})
    results.save(tmp_path / "run")
    plots = tmp_path / "run" / "plots"
    assert (plots / "cost_to_go_runs_00_sb-mountain-car-tiles-cost-to-go.png").stat().st_size > 10_000
    assert (plots / "steps_per_episode.png").exists() and (plots / "cost_to_go.png").exists()
    skipped = (plots / "skipped.txt").read_text() if (plots / "skipped.txt").exists() else ""
    assert "cost_to_go" not in skipped and "steps_per_episode" not in skipped
    assert sorted(k.split("/")[1] for k in results.snapshots) == ["1", "12", "end"]


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    folder = tmp_path_factory.mktemp("tiles") / "run"
    results = tdlab.run("sb-mountain-car-tiles", set=SMALL)
    results.save(folder)
    return results, folder


def test_a_short_run_draws_steps_cost_to_go_and_one_runs_surfaces(small):
    results, folder = small
    plots = folder / "plots"
    names = {p.name for p in plots.glob("*.png")}
    assert {"steps_per_episode.png", "cost_to_go.png"} <= names
    runs = sorted(n for n in names if n.startswith("cost_to_go_runs_"))
    assert len(runs) == 3 and runs[0].startswith("cost_to_go_runs_00_alpha-0-1-8")
    skipped = (plots / "skipped.txt").read_text() if (plots / "skipped.txt").exists() else ""
    assert "cost_to_go" not in skipped and "steps_per_episode" not in skipped


def test_steps_are_drawn_on_a_log_axis_from_the_episodes_table(small):
    results, _ = small
    curves = steps_curves(results.episodes, results.agents)
    lengths = results.episodes.pivot(index="agent", columns="episode", values="length")
    for item in curves:
        members = results.agents.loc[results.agents["config"] == item["config"], "agent"]
        assert np.allclose(item["mean"], lengths.loc[members].to_numpy().mean(axis=0))
        assert list(item["x"]) == list(range(1, 7))
    fig, ax = subplots()
    draw_steps_per_episode(ax, curves, cap=3000)
    assert ax.get_yscale() == "log"
    first = steps_curves(results.episodes, results.agents, first=2)
    assert all(list(item["x"]) == [1, 2] for item in first)


def test_a_snapshots_surface_is_what_a_run_that_stopped_there_learned(small):
    """The snapshot after 1 episode, read through the final hash table, is the cost-to-go of a 1-episode run."""
    results, _ = small
    _, configurations = expand(results.config)
    configuration = configurations[2]
    low, high, _ = observation_bounds(configuration.study)
    agent, surfaces = snapshot_surfaces(results, configuration, low, high, n=12)
    assert [(label, episode) for label, episode, *_ in surfaces] == [("1", 1), ("end", 6)]
    assert int(results.learned[f"{agent}/iht_counts"][1]) == 0  # the table never filled
    one = tdlab.run("sb-mountain-car-tiles", set={**SMALL, "episodes": 1, "snapshots": []})
    member = one.agents[(one.agents["config"] == 2) & (one.agents["seed"] == 0)]["agent"].iloc[0]
    _, _, expected = cost_to_go([trained_agent(one, int(member))], low, high, 12)
    assert np.allclose(surfaces[0][4], expected, atol=1e-12)
    _, _, final = cost_to_go([trained_agent(results, agent)], low, high, 12)
    assert np.allclose(surfaces[1][4], final, atol=1e-12)
    assert not np.allclose(surfaces[0][4], surfaces[1][4])
