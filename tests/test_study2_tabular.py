"""Study 2's pieces: GLIE, uniform Q0, snapshots, convergence to Q*, value heatmaps."""

import gymnasium as gym
import numpy as np
import pytest

import tdlab
from tdlab.engine.agents import make_agent
from tdlab.exploration.schedules import GLIE, epsilon_at
from tdlab.experiment.study import expand, read_study
from tdlab.plots.value_heatmaps import value_map

CHAIN = {
    "name": "chain",
    "env": {"id": "tdlab/Chain-v0", "n_states": 7, "max_episode_steps": 60},
    "features": {"kind": "discrete"},
    "learner": {"kind": "tabular", "alpha": 0.2, "gamma": 0.9, "q_init": 0.0},
    "exploration": {"epsilon": 0.5},
    "episodes": 600,
    "seeds": 3,
}


def q_star(P: dict, n_states: int, n_actions: int, gamma: float, sweeps: int = 2000) -> np.ndarray:
    """Value iteration on a Gymnasium-style model ``P[s][a] = [(p, s', r, done), …]``: Q*[s, a]."""
    Q = np.zeros((n_states, n_actions))
    for _ in range(sweeps):
        V = Q.max(axis=1)
        Q = np.array([[sum(p * (r + (0.0 if done else gamma * V[s2])) for p, s2, r, done in P[s][a])
                       for a in range(n_actions)] for s in range(n_states)])
    return Q


def chain_model(n: int) -> dict:
    P = {}
    for s in range(n):
        left, right = max(s - 1, 0), s + 1
        P[s] = {0: [(1.0, left, 0.0, False)], 1: [(1.0, right, 1.0 if right == n - 1 else 0.0, right == n - 1)]}
    P[n - 1] = {0: [(1.0, n - 1, 0.0, True)], 1: [(1.0, n - 1, 0.0, True)]}
    return P


def test_glie_values():
    params = np.array([2221.0, 0.0, 0.0])
    assert epsilon_at(GLIE, params, 0) == 1.0
    assert epsilon_at(GLIE, params, 2221) == 0.5
    assert epsilon_at(GLIE, params, 20000) == pytest.approx(2221 / 22221)
    assert epsilon_at(GLIE, params, 20000) == pytest.approx(0.1, abs=0.001)
    results = tdlab.run(dict(CHAIN, exploration={"epsilon": {"kind": "glie", "b": 3}}, episodes=5, seeds=1))
    assert np.allclose(results.episodes["epsilon"], [3 / 3, 3 / 4, 3 / 5, 3 / 6, 3 / 7])


def test_compiled_tabular_q_learning_reaches_q_star_on_a_chain():
    results = tdlab.run(CHAIN)
    assert results.run["engine"] == ["compiled"]
    target = q_star(chain_model(7), 7, 2, 0.9)
    for agent in range(3):
        Q = results.learned[f"{agent}/w"].T  # (states, actions)
        assert np.abs(Q[:-1] - target[:-1]).max() < 1e-3  # the goal state is terminal: never updated


def test_python_path_reaches_q_star_on_frozen_lake():
    study = {
        "name": "lake", "env": {"id": "FrozenLake-v1", "is_slippery": False, "max_episode_steps": 100},
        "features": {"kind": "discrete"}, "learner": {"kind": "tabular", "alpha": 0.5, "gamma": 0.9},
        "exploration": {"epsilon": 1.0}, "episodes": 1500, "seeds": 2,
    }
    results = tdlab.run(study)
    env = gym.make("FrozenLake-v1", is_slippery=False).unwrapped
    target = q_star(env.P, 16, 4, 0.9)
    holes_or_goal = {5, 7, 11, 12, 15}
    reachable = [s for s in range(16) if s not in holes_or_goal]
    for agent in range(2):
        Q = results.learned[f"{agent}/w"].T
        assert np.abs(Q[reachable] - target[reachable]).max() < 0.02


def test_uniform_q0_is_drawn_per_agent_and_snapshot_0_is_the_initial_table():
    study = dict(CHAIN, learner={"kind": "tabular", "alpha": 0.2, "gamma": 0.9,
                                 "q_init": {"kind": "uniform", "low": -2.0, "high": 0.0}},
                 snapshots=[0, 1, "half", "end"], episodes=40, test_episodes=2)
    results = tdlab.run(study)
    _, configurations = expand(study)
    initial = [make_agent(k, k, configurations[0], 1, 2, 7).w for k in range(3)]
    for k in range(3):
        assert np.array_equal(results.snapshots[f"{k}/0"], initial[k])
        assert initial[k].min() >= -2.0 and initial[k].max() < 0.0
        assert np.array_equal(results.snapshots[f"{k}/end"], results.learned[f"{k}/w"])
    assert not np.array_equal(initial[0], initial[1])
    # "1" is the table after exactly one training episode; "half" after 20.
    for label, episodes in (("1", 1), ("half", 20)):
        short = tdlab.run(dict(study, snapshots=[], episodes=episodes, test_episodes=0))
        for k in range(3):
            assert np.array_equal(results.snapshots[f"{k}/{label}"], short.learned[f"{k}/w"])
    assert results.run["snapshots"] == [{"label": "0", "episode": 0}, {"label": "1", "episode": 1},
                                        {"label": "half", "episode": 20}, {"label": "end", "episode": 40}]


def test_python_path_snapshots_match_the_compiled_engine():
    study = dict(CHAIN, snapshots=[0, 3, "end"], episodes=10)
    compiled = tdlab.run(study)
    python = tdlab.run(study, engine="python")
    # The chain is deterministic and both engines draw ε-greedy from the same stream.
    for key, table in compiled.snapshots.items():
        assert np.array_equal(table, python.snapshots[key]), key


def test_value_map_takes_max_over_actions_and_averages_the_other_axes():
    bins = [2, 3, 4, 5]
    Q = np.zeros((2, *bins))
    rng = np.random.default_rng(0)
    Q[0] = rng.normal(size=bins)
    Q[1] = rng.normal(size=bins)
    expected = np.maximum(Q[0], Q[1]).mean(axis=(1, 3))  # keep dims 0 and 2
    assert np.allclose(value_map(Q.reshape(2, -1), bins, (0, 2)), expected)
    # By hand: V is 1 only where x-bin 1 and θ-bin 3 meet in a quarter of the (ẋ, θ̇) cells.
    Q = np.zeros((2, *bins))
    Q[1, 1, :, 3, :2] = 1.0  # 3 ẋ-bins × 2 θ̇-bins of 15
    V = value_map(Q.reshape(2, -1), bins, (0, 2))
    assert V.shape == (2, 4)
    assert V[1, 3] == pytest.approx(6 / 15) and V.sum() == pytest.approx(6 / 15)


def test_preset_is_the_studys_design():
    raw = read_study("cartpole-exploration")
    study, configurations = expand(raw)
    assert study.env.id == "CartPole-v0" and study.episodes == 20000 and study.seeds == 10
    cases = {c.label: c.study for c in configurations}
    assert len(cases) == 4
    glie = cases["GLIE b=2221"].exploration.epsilon
    assert glie.kind == "glie" and glie.b == 2221
    assert cases["constant eps=0.2"].exploration.epsilon.value == 0.2
    assert cases["greedy, Q0=0"].exploration.epsilon.value == 0.0 and cases["greedy, Q0=0"].learner.q_init == 0.0
    assert cases["greedy, Q0=50"].exploration.epsilon.value == 0.0 and cases["greedy, Q0=50"].learner.q_init == 50.0
    assert study.snapshots == [0, 1, "half", "end"]


def test_exploration_cases_show_the_studys_picture():
    """A short run of the preset: greedy with Q0 = 0 gets stuck, optimism and ε explore."""
    results = tdlab.run("cartpole-exploration", seeds=3, episodes=3000, test_episodes=0, set={"snapshots": []})
    final = results.summary.set_index("case")["final_return_mean"]
    assert final["greedy, Q0=0"] < 60
    assert final["greedy, Q0=50"] > 100 and final["constant eps=0.2"] > 100
    assert set(results.episodes["learner.q_init"]) == {0.0, 50.0}


@pytest.mark.parametrize("override, named", [
    ({"learner.q_init": {"kind": "uniform", "low": 0, "high": -2}}, "learner.q_init"),
    ({"snapshots": [0, 999999]}, "snapshots"),
    ({"snapshots": ["middle"]}, "middle"),
    ({"features.bins": [6, 6, 8]}, "features"),
    ({"features.low": [-2.4, -3.0, 0.5, -3.5]}, "low"),
])
def test_bad_tabular_settings_name_the_key(override, named):
    with pytest.raises(tdlab.UserError, match=named):
        tdlab.run("cartpole-exploration", set=override, episodes=10)


def test_cli_run_of_the_preset_draws_value_heatmaps(tmp_path):
    from typer.testing import CliRunner

    from tdlab.cli import app

    out = tmp_path / "run"
    result = CliRunner().invoke(app, ["run", "cartpole-exploration", "--out", str(out), "--seeds", "2",
                                      "--episodes", "40", "--set", "test_episodes=2"])
    assert result.exit_code == 0, result.output
    heatmaps = sorted(p.name for p in (out / "plots").glob("value_heatmaps_*.png"))
    assert len(heatmaps) == 4 and heatmaps[0].startswith("value_heatmaps_00_constant")
    loaded = tdlab.Results.load(out)
    assert len(loaded.snapshots) == 4 * 2 * 4  # cases × seeds × moments
    assert loaded.snapshots["0/0"].shape == (2, 6 * 6 * 8 * 8)
