"""Tile-coded policies: the run folder keeps the IHT, the runtime computes the same tiles and acts as tdlab does."""

import json
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import tdlab
from tdlab import runtime
from tdlab.agent import load_agent
from tdlab.engine.python_runner import make_env
from tdlab.streams import env_seed
from tdlab.experiment.study import expand
from tdlab.export import export_policy
from tdlab.features import tiles as T
from tdlab.plots import plot_results
from tdlab.runtime import Policy, PolicyError

from test_export_runtime import INTERPRETERS, interpreter

STUDY = {
    "name": "tiles-car", "env": {"id": "MountainCar-v0", "max_episode_steps": 1000},
    "features": {"kind": "tiles", "tilings": 8, "tiles": 8, "iht_size": 4096},
    "learner": {"kind": "linear", "rule": "sarsa", "alpha": 0.0625, "gamma": 1.0},
    "exploration": {"epsilon": 0.0}, "episodes": 12, "seeds": 1, "seed": 3, "test_episodes": 4,
    "cases": [
        {"label": "room"},
        # 64 tiles for 8 tilings: the table fills in the first episode and every later new tile is hashed.
        {"label": "full", "features.iht_size": 64, "features.tiles": [6, 9], "exploration.epsilon": 0.1},
    ],
}
OBSERVATIONS = np.column_stack([np.random.default_rng(2).uniform(-1.3, 0.7, 400),
                                np.random.default_rng(3).uniform(-0.08, 0.08, 400)])


@pytest.fixture(scope="module")
def tiles_run(tmp_path_factory):
    directory = tmp_path_factory.mktemp("tiles") / "run"
    results = tdlab.run(STUDY)
    assert results.run["engine"] == ["compiled"]
    results.save(directory, plots=plot_results)
    return directory, results


def test_the_run_folder_keeps_the_index_hash_table(tiles_run):
    directory, results = tiles_run
    room, full = results.learned["0/iht_counts"], results.learned["1/iht_counts"]
    assert 8 < room[T.COUNT] < 4096 and room[T.OVERFULL] == 0
    assert full[T.COUNT] == 64 and full[T.OVERFULL] > 1000
    trained = load_agent(directory, 1)
    agent = trained._featurize.agent
    np.testing.assert_array_equal(agent.iht_keys, results.learned["1/iht_keys"])
    np.testing.assert_array_equal(agent.iht_slots, results.learned["1/iht_slots"])  # rebuilt from the keys: the same
    before = agent.iht_counts.copy()
    for obs in OBSERVATIONS:
        trained.act(obs)
    np.testing.assert_array_equal(agent.iht_counts, before)  # acting never changes the learned table


def test_q_values_of_many_observations_are_each_ones_q_values_bit_for_bit(tiles_run):
    """The batch (one compiled loop) equals the one-observation call row by row, a full, hashing table included."""
    directory, _ = tiles_run
    for agent in (0, 1):
        trained = load_agent(directory, agent)
        table = trained._featurize.agent
        before = (table.iht_keys.copy(), table.iht_slots.copy(), table.iht_counts.copy())
        many = trained.q_values_many(OBSERVATIONS)
        assert many.shape == (len(OBSERVATIONS), trained.w.shape[0]) and np.abs(many).max() > 0.1
        np.testing.assert_array_equal(many, np.array([trained.q_values(obs) for obs in OBSERVATIONS]))
        for was, now in zip(before, (table.iht_keys, table.iht_slots, table.iht_counts)):
            np.testing.assert_array_equal(now, was)  # looking up never inserts
    with pytest.raises(ValueError, match="observations: expected an N × observation-size array"):
        trained.q_values_many(OBSERVATIONS[0])


def test_the_cost_to_go_grid_is_the_mean_of_each_points_values(tiles_run):
    """cost_to_go evaluates the whole grid at once; each point is still −max_a q at (p_j, v_i), averaged over agents."""
    from tdlab.plots.cost_to_go import cost_to_go

    directory, _ = tiles_run
    agents = [load_agent(directory, 0), load_agent(directory, 1)]
    low, high = (-1.2, -0.07), (0.6, 0.07)
    positions, velocities, C = cost_to_go(agents, low, high, n=9)
    expected = np.zeros((9, 9))
    for agent in agents:
        for i, v in enumerate(np.linspace(low[1], high[1], 9)):
            for j, p in enumerate(np.linspace(low[0], high[0], 9)):
                expected[i, j] -= agent.q_values(np.array([p, v])).max()
    np.testing.assert_array_equal(positions, np.linspace(low[0], high[0], 9))
    np.testing.assert_array_equal(velocities, np.linspace(low[1], high[1], 9))
    np.testing.assert_array_equal(C, expected / 2)
    assert np.ptp(C) > 0  # the grid is not flat: rows and columns cannot be swapped unnoticed
    assert not np.array_equal(C, C.T)


def test_the_runtime_gives_tdlabs_q_values_bit_for_bit(tiles_run, tmp_path):
    directory, _ = tiles_run
    for agent in (0, 1):
        trained = load_agent(directory, agent)
        policy = export_policy(directory, agent, tmp_path / f"p{agent}.json")
        assert policy.kind == "tiles" and policy.n_features == trained.w.shape[1]
        assert np.abs(trained.w).max() > 0.1, "the agent learned something"
        coding = trained._featurize.tile_coding
        for obs in OBSERVATIONS:
            assert policy.q_values(obs.tolist()) == trained.q_values(obs).tolist()
            assert policy.act(obs.tolist()) == trained.act(obs)
            idx = np.zeros(coding.tilings, dtype=np.int64)
            trained._featurize(obs, idx)
            assert policy.active_tiles(obs.tolist()) == idx.tolist()
        data = json.loads((tmp_path / f"p{agent}.json").read_text())
        assert data["features"]["tilings"] == 8 and len(data["features"]["coordinates"]) <= data["features"]["iht_size"]


def test_the_runtime_replays_the_test_phase(tiles_run, tmp_path):
    """The test episodes' start states are the env's next resets after training; the runtime drives them alike."""
    directory, results = tiles_run
    _, configurations = expand(STUDY)
    for agent in (0, 1):
        study = configurations[agent].study
        policy = export_policy(directory, agent, tmp_path / f"p{agent}.json")
        env = make_env(study)
        env.reset(seed=env_seed(study.seed, 0))
        for _ in range(study.episodes - 1):
            env.reset()
        rows = results.episodes[(results.episodes["agent"] == agent) & (results.episodes["phase"] == "test")]
        lengths = []
        for _ in range(study.test_episodes):
            obs, _ = env.reset()
            t = 0
            while True:
                obs, _, terminated, truncated, _ = env.step(policy.act([float(v) for v in obs]))
                t += 1
                if terminated or truncated:
                    break
            lengths.append(t)
        assert lengths == rows["length"].tolist()
        env.close()


@settings(max_examples=2000, deadline=None)
@given(st.lists(st.integers(-(2 ** 63), 2 ** 63 - 1) | st.integers(-40, 40), max_size=6))
def test_the_runtimes_hash_is_cpythons_and_the_compiled_one(values):
    assert runtime.tuple_hash(tuple(values)) == hash(tuple(values)) == T.tuple_hash(np.array(values, dtype=np.int64))


@pytest.mark.parametrize("which", INTERPRETERS)
def test_the_runtime_alone_acts_like_tdlab(which, tiles_run, tmp_path):
    python = interpreter(which)
    import tdlab.runtime as module

    directory, _ = tiles_run
    (tmp_path / "runtime.py").write_text(open(module.__file__).read())
    observations = OBSERVATIONS[:60].tolist()
    expected = []
    for agent in (0, 1):
        export_policy(directory, agent, tmp_path / f"p{agent}.json")
        trained = load_agent(directory, agent)
        expected.append([[trained.act(np.array(o)) for o in observations], trained.q_values(observations[0]).tolist()])
    code = ("import sys, json; sys.path.insert(0, '.'); import runtime\n"
            f"obs = json.loads({json.dumps(json.dumps(observations))})\n"
            "out = []\n"
            "for k in range(2):\n"
            "    p = runtime.Policy.load('p{}.json'.format(k))\n"
            "    out.append([[p.act(o) for o in obs], p.q_values(obs[0])])\n"
            "print(json.dumps(out))\n"
            "print(sorted(m for m in ('numpy', 'tdlab', 'numba') if m in sys.modules))\n")
    done = subprocess.run([python, "-I", "-S", "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert json.loads(lines[0]) == expected
    assert lines[1] == "[]"


def test_a_bad_tiles_policy_is_refused_naming_the_field(tiles_run, tmp_path):
    directory, _ = tiles_run
    export_policy(directory, 1, tmp_path / "p.json")
    good = json.loads((tmp_path / "p.json").read_text())
    for change, message in [
        (lambda d: d["features"].update(tilings=0), r"features\.tilings: must be at least 1"),
        (lambda d: d["features"]["tiles"].pop(), r"features\.tiles: has 1 entries"),
        (lambda d: d["features"].update(iht_size=4), r"features\.iht_size: must be at least 8"),
        (lambda d: d["features"]["coordinates"].append([0, 1, 2]), r"features\.coordinates: has 65 rows"),
        (lambda d: d["features"]["coordinates"].__setitem__(3, d["features"]["coordinates"][0]),
         r"features\.coordinates\[3\]: repeats features\.coordinates\[0\]"),
        (lambda d: d["features"]["coordinates"][2].__setitem__(0, 8), r"features\.coordinates\[2\]\[0\]: the tiling"),
        (lambda d: d["features"]["coordinates"][2].__setitem__(1, 1.5), r"features\.coordinates\[2\]\[1\]: must be an "
                                                                         "integer"),
        (lambda d: d["features"]["high"].__setitem__(0, -2.0), r"features\.high\[0\]: must be greater"),
        (lambda d: d["weights"][2].pop(), r"weights\[2\]: has 63 values but features\.iht_size is 64"),
    ]:
        bad = json.loads(json.dumps(good))
        change(bad)
        with pytest.raises(PolicyError, match=message):
            Policy.from_dict(bad)


def test_the_figures_of_a_tile_coded_run_are_drawn_and_tdlab_plot_redraws_them(tiles_run, tmp_path):
    import shutil

    from typer.testing import CliRunner

    from tdlab.cli import app

    directory, _ = tiles_run
    plots = directory / "plots"
    assert {"cost_to_go.png", "steps_per_episode.png", "learning_curves.png"} <= {p.name for p in plots.iterdir()}
    assert not (plots / "skipped.txt").exists() or "cost_to_go" not in (plots / "skipped.txt").read_text()
    copy = tmp_path / "copy"
    shutil.copytree(directory, copy)
    shutil.rmtree(copy / "plots")
    redraw = CliRunner().invoke(app, ["plot", str(copy)])
    assert redraw.exit_code == 0, redraw.output
    assert (copy / "plots" / "cost_to_go.png").stat().st_size > 10_000
