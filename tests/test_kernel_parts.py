"""The kernel of a study is assembled from compiled parts: which parts, how, and what it holds in memory."""

import numpy as np
import pytest

from tdlab.engine import build_agents, simulate
from tdlab.engine.assemble import kernel_module, source
from tdlab.engine.parts import CONTRACT, gather, parts_of
from tdlab.engine.python_runner import Featurizer
from tdlab.envs.compiled import COMPILED_ENVS
from tdlab.experiment.study import expand, read_study


def agents_of(raw_or_preset, **overrides):
    raw = read_study(raw_or_preset) if isinstance(raw_or_preset, str) else raw_or_preset
    raw = {**raw, **overrides}
    _, configurations = expand(raw)
    return build_agents(configurations)


@pytest.mark.parametrize("preset,key", [
    ("cartpole-exploration", "cartpole-raw-bins-tabular-q_learning"),
    ("lab7-linear-cartpole", "cartpole-affine-random_units-linear-q_learning"),  # raw: m = 0, h = 1
    ("mountaincar", "mountain_car-raw-bins-tabular-q_learning"),
    ("robot-collision-avoidance", "robot-raw-bins-tabular-q_learning"),
])
def test_each_preset_is_made_of_the_parts_it_names(preset, key):
    agents, _ = agents_of(preset, seeds=1, episodes=2)
    assert parts_of(agents[0], agents[0].study.env.id).key == key


def test_a_study_chooses_scaling_learner_and_rule_parts_by_its_keys():
    agents, _ = agents_of("mountaincar-linear", seeds=1, episodes=2)
    keys = {parts_of(a, a.study.env.id).key for a in agents}
    # The notebook's standardized random units and Study 1's raw ones share the affine kernel (raw: m = 0, h = 1).
    assert keys == {"mountain_car-affine-random_units-linear-q_learning",
                    "mountain_car-clipped-fourier-linear_scaled-q_learning",
                    "mountain_car-clipped-rbf-linear-q_learning"}
    visits, _ = agents_of("cartpole-exploration", seeds=1, episodes=2,
                          learner={"kind": "tabular", "rule": "sarsa", "alpha": {"kind": "visits", "power": 1.0},
                                   "gamma": 0.99})
    assert parts_of(visits[0], "CartPole-v0").key == "cartpole-raw-bins-tabular_visits-sarsa"


def test_the_assembled_module_binds_each_contract_name_to_one_part_and_holds_no_kind_dispatch():
    agents, _ = agents_of("mountaincar", seeds=1, episodes=2)
    parts = parts_of(agents[0], "MountainCar-v0")
    text = source(parts, n_stats=2, n_actions=agents[0].w.shape[0], obs_dim=agents[0].obs_dim)
    for part in parts.roles:
        for name in CONTRACT[part.role]:
            assert f"from {part.module} import {part.binding(name)} as {name}\n" in text
    loop = text[text.index("# LOOP:"):]
    for word in ("kind ==", "env_kind", "feat_kind", "learner_kind", "rule =="):
        assert word not in loop.replace("alpha_kind", "")
    assert "N_STATS = 2" in text
    assert "N_ACTIONS = 3" in text and "OBS_DIM = 2" in text  # MountainCar's, constants of the kernel


def test_the_python_path_calls_the_kernels_own_parts():
    agents, _ = agents_of("mountaincar-linear", seeds=1, episodes=2)
    agent = agents[0]
    parts = parts_of(agent, "MountainCar-v0")
    kernel = kernel_module(parts, len(COMPILED_ENVS["MountainCar-v0"].stats), agent.w.shape[0], agent.obs_dim)
    featurize = Featurizer(agent)
    assert featurize._encode is kernel.encode
    assert featurize._scale is kernel.scale_obs
    assert parts.learner.function("update") is kernel.update


@pytest.mark.parametrize("learner,rule", [
    ({"kind": "tabular", "rule": "double_q"}, "double_q"),
    ({"kind": "tabular", "rule": "sarsa", "lambda": 0.5}, "sarsa_lambda"),
    ({"kind": "tabular", "rule": "q_learning", "lambda": 0.5, "traces": "replacing"}, "watkins_q"),
    ({"kind": "tabular", "rule": "expected_sarsa"}, "expected_sarsa"),
])
def test_the_python_paths_step_binds_the_kernels_rule_and_learner_functions(learner, rule):
    from tdlab.engine.assemble import step_module
    from tdlab.experiment.study import expand

    study = {"name": "k", "env": {"id": "CliffWalking-v1", "max_episode_steps": 20}, "learner": {"alpha": 0.5, "gamma": 0.9, **learner},
             "episodes": 1, "seeds": 1}
    _, configurations = expand(study)
    agents, _ = build_agents(configurations, "compiled")
    parts = parts_of(agents[0], "CliffWalking-v1")
    assert parts.rule.name == rule
    kernel = kernel_module(parts, len(COMPILED_ENVS["CliffWalking-v1"].stats), agents[0].w.shape[0],
                           agents[0].obs_dim)
    step = step_module(parts.learner, parts.rule)
    for name in ("learn", "rule_values", "episode_start", "values", "value", "update", "trace_visit",
                 "trace_update", "trace_dutch", "trace_clear"):
        assert getattr(step, name) is getattr(kernel, name)
    text = source(parts, 0, agents[0].w.shape[0], agents[0].obs_dim)
    assert f"from {parts.rule.module} import learn as learn\n" in text
    assert f"from {parts.rule.module} import rule_scratch as rule_scratch\n" in text


def test_a_kernel_module_is_written_once_and_reused(tmp_path):
    agents, _ = agents_of("cartpole-exploration", seeds=1, episodes=2)
    parts = parts_of(agents[0], "CartPole-v0")
    first = kernel_module(parts, 0, 2, 4)
    path = first.__file__
    stamp = __import__("os").stat(path).st_mtime_ns
    assert kernel_module(parts, 0, 2, 4) is first
    assert __import__("os").stat(path).st_mtime_ns == stamp


def test_a_populations_tables_exist_once_from_building_to_the_end_of_the_run():
    agents, compiled = agents_of("cartpole-exploration", seeds=3, episodes=5, test_episodes=1)
    base = agents[0].w.base
    assert base is not None and base.shape == (len(agents),) + agents[0].w.shape
    assert all(a.w.base is base for a in agents)
    before = [a.w.copy() for a in agents]
    simulate(agents, compiled)
    assert all(a.w.base is base for a in agents), "the run copied the tables"
    assert any(not np.array_equal(a.w, b) for a, b in zip(agents, before)), "the agents did not learn in place"


def test_gather_returns_consecutive_rows_without_copying_and_stacks_anything_else():
    block = np.empty((4, 2, 3))
    block[...] = np.arange(24.0).reshape(4, 2, 3)

    class Holder:
        def __init__(self, w):
            self.w = w

    rows = [Holder(block[k]) for k in (1, 2, 3)]
    view = gather(rows, "w")
    assert view.base is block and np.shares_memory(view, block) and view.shape == (3, 2, 3)
    shuffled = [Holder(block[k]) for k in (2, 0)]
    stacked = gather(shuffled, "w")
    assert not np.shares_memory(stacked, block)
    assert np.array_equal(stacked, block[[2, 0]])
    assert all(h.w.base is stacked for h in shuffled)
