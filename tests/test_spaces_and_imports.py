"""Observations the python path accepts, and ``env.import`` for a user's own environment."""

import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

import tdlab
from tdlab.api import prepare
from tdlab.errors import UserError
from tdlab.features.discrete import discrete_index
from conftest import tiny_linear_study

HERE = Path(__file__).parent

GRID_WALK = {
    "name": "grid-walk",
    "env": {"id": "tdlabtest/GridWalk-v0", "import": "gridwalk_envs"},
    "learner": {"kind": "tabular", "alpha": 0.5, "gamma": 0.9},  # no features key: discrete by default
    "exploration": {"epsilon": 0.2},
    "episodes": 200, "seeds": 2, "test_episodes": 3,
}


def test_discrete_index_flattens_row_major_from_each_start():
    tuple_index = discrete_index(gym.spaces.Tuple((gym.spaces.Discrete(32), gym.spaces.Discrete(11),
                                                   gym.spaces.Discrete(2))))
    assert tuple_index.n_states == 704
    assert tuple_index((0, 0, 0)) == 0 and tuple_index((31, 10, 1)) == 703
    assert tuple_index((5, 3, 1)) == np.ravel_multi_index((5, 3, 1), (32, 11, 2))
    multi = discrete_index(gym.spaces.MultiDiscrete([3, 4], start=[1, 1]))
    assert multi.n_states == 12 and multi(np.array([1, 1])) == 0 and multi(np.array([3, 4])) == 11
    shifted = discrete_index(gym.spaces.Discrete(5, start=-2))
    assert shifted.n_states == 5 and shifted(-2) == 0 and shifted(2) == 4
    with pytest.raises(ValueError, match="outside"):
        multi(np.array([0, 1]))
    assert discrete_index(gym.spaces.Box(-1, 1, (2,))) is None


def test_a_users_environment_from_env_import_with_multidiscrete_observations_learns():
    results = tdlab.run(GRID_WALK)
    assert results.run["engine"] == ["python"]
    assert results.learned["0/w"].shape == (4, 12)
    test = results.episodes[results.episodes["phase"] == "test"]
    assert (test["length"] == 5).all()  # the shortest path: 2 down, 3 right


def test_blackjacks_tuple_observation_is_one_table_index():
    results = tdlab.run({"name": "blackjack", "env": {"id": "Blackjack-v1", "max_episode_steps": 20},
                         "learner": {"kind": "tabular", "alpha": 0.1, "gamma": 1.0},
                         "episodes": 50, "seeds": 1, "test_episodes": 5})
    assert results.learned["0/w"].shape == (2, 32 * 11 * 2)
    assert len(results.episodes) == 55


def test_env_import_refuses_what_it_cannot_import():
    with pytest.raises(UserError, match="env.import: cannot import 'no_such_module_xyz'"):
        tdlab.run({**GRID_WALK, "env": {"id": "tdlabtest/Nope-v0", "import": "no_such_module_xyz"}})
    with pytest.raises(UserError, match="env.import"):
        tdlab.run({**GRID_WALK, "env": {"id": "x", "import": "../evil.py"}})


def test_box_observations_without_features_name_the_key():
    with pytest.raises(UserError, match="features.kind: CartPole-v1 has Box observations"):
        tdlab.run({**GRID_WALK, "env": {"id": "CartPole-v1"}}, engine="python")


def test_unknown_plot_hints_are_refused():
    with pytest.raises(UserError, match="plots.colour: unknown key"):
        prepare({**GRID_WALK, "plots": {"colour": "red"}})
    with pytest.raises(UserError, match="plots.learning_curves.hue: 'learner.alpha' is not a key"):
        prepare({**GRID_WALK, "plots": {"learning_curves": {"hue": "learner.alpha"}}})
    with pytest.raises(UserError, match="plots.value_heatmap.y"):
        prepare({**GRID_WALK, "plots": {"value_heatmap": {"y": 3}}})


def test_the_cli_imports_the_module_named_in_the_study_file(tmp_path):
    study = tmp_path / "study.yaml"
    study.write_text(yaml.safe_dump({**GRID_WALK, "episodes": 20}))
    result = subprocess.run([sys.executable, "-m", "tdlab.cli", "run", str(study), "--out", str(tmp_path / "run"),
                             "--no-plots"], capture_output=True, text=True, cwd=HERE,
                            env={**os.environ, "PYTHONPATH": str(HERE)})
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "run" / "episodes.parquet").is_file()


# ------------------------------------------------------------------ env.import for every id (issue 20, point 6)
def _module_in_current_folder(tmp_path, monkeypatch, stem: str, source: str) -> str:
    """A module file in a fresh folder that becomes the current folder; its (unique) name."""
    name = f"{stem}_{abs(hash(str(tmp_path))) % 10**8}"
    (tmp_path / f"{name}.py").write_text(source)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p not in ("", ".", str(tmp_path))])
    return name


@pytest.mark.parametrize("stem, source, expected", [
    ("raises", "raise RuntimeError('the lab is closed')\n", r"importing '{}' raised RuntimeError: the lab is closed"),
    ("broken", "def f(:\n    pass\n", r"'{}' has a syntax error \({}\.py, line 1"),
    ("exits", "import sys\nsys.exit(0)\n", r"importing '{}' called sys.exit\(0\)"),
    ("needs", "import no_such_dependency_xyz\n", r"importing '{}' raised ModuleNotFoundError: .*no_such_dependency_xyz"),
])
def test_env_import_is_refused_for_an_id_with_a_compiled_kernel(tmp_path, monkeypatch, stem, source, expected):
    name = _module_in_current_folder(tmp_path, monkeypatch, stem, source)
    study = tiny_linear_study(env={"id": "CartPole-v1", "max_episode_steps": 50, "import": name})
    with pytest.raises(UserError, match=expected.format(name, name)):
        prepare(study)
    assert name not in sys.modules


def test_a_missing_module_is_refused_for_an_id_with_a_compiled_kernel():
    study = tiny_linear_study(env={"id": "CartPole-v1", "max_episode_steps": 50, "import": "no_such_module_abc"})
    with pytest.raises(UserError, match="env.import: cannot import 'no_such_module_abc'"):
        prepare(study)


def test_a_module_in_the_current_folder_is_imported_and_the_path_is_left_as_it_was(tmp_path, monkeypatch):
    name = _module_in_current_folder(tmp_path, monkeypatch, "marks", "IMPORTED = True\n")
    before = list(sys.path)
    prepare(tiny_linear_study(env={"id": "CartPole-v1", "max_episode_steps": 50, "import": name}, grid={}, seeds=1))
    assert sys.modules[name].IMPORTED is True
    assert sys.path == before


CWD_MODULE = """\
import gymnasium as gym
gym.register("cwdtest/{name}-v0", entry_point="gymnasium.envs.classic_control:CartPoleEnv", max_episode_steps=20)
"""


def _console_script_run(tmp_path, module_source: str) -> subprocess.CompletedProcess:
    """``tdlab run`` as the console script runs it: sys.path[0] is the script's folder, not the current one."""
    project, scripts = tmp_path / "project", tmp_path / "bin"
    project.mkdir()
    scripts.mkdir()
    (scripts / "tdlab_entry.py").write_text("import sys\nfrom tdlab.cli import main\nsys.exit(main())\n")
    name = "cwd_envs"
    (project / f"{name}.py").write_text(module_source.format(name="Cart"))
    study = tiny_linear_study(env={"id": "cwdtest/Cart-v0", "import": name}, grid={}, seeds=1, episodes=3,
                              test_episodes=1)
    (project / "study.yaml").write_text(yaml.safe_dump(study))
    src = str(Path(tdlab.__file__).parents[1])
    return subprocess.run([sys.executable, str(scripts / "tdlab_entry.py"), "run", "study.yaml", "--out",
                           str(tmp_path / "run"), "--no-plots"], capture_output=True, text=True, cwd=project,
                          env={**os.environ, "PYTHONPATH": src}, timeout=300)


def test_the_console_script_imports_a_module_from_the_folder_it_runs_in(tmp_path):
    result = _console_script_run(tmp_path, CWD_MODULE)
    assert result.returncode == 0, result.stdout + result.stderr
    assert (tmp_path / "run" / "episodes.parquet").is_file()


def test_a_module_that_exits_while_imported_is_refused_by_the_cli(tmp_path):
    result = _console_script_run(tmp_path, "import sys\nsys.exit(0)\n")
    assert result.returncode == 2, result.stdout + result.stderr
    assert "env.import: importing 'cwd_envs' called sys.exit(0)" in result.stderr + result.stdout
    assert "Traceback" not in result.stderr
    assert not (tmp_path / "run").exists()
