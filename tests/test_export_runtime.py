"""`tdlab export` and the standard-library runtime: same choices as tdlab, strict files, refusals."""

from __future__ import annotations

import ast
import copy
import glob
import itertools
import json
import math
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import tdlab
from tdlab import runtime
from tdlab.agent import load_agent
from tdlab.cli import app
from tdlab.export import export_policy, policy_dict
from tdlab.features.bins import bin_index
from tdlab.runtime import ObservationError, Policy, PolicyError
from system_packages import require

runner = CliRunner()

MOUNTAIN_CAR = {
    "name": "export-car",
    "env": {"id": "MountainCar-v0"},
    "features": {"kind": "bins", "bins": [20, 20], "low": [-1.2, -0.07], "high": [0.6, 0.07]},
    "learner": {"kind": "tabular", "alpha": 0.1, "gamma": 0.9, "q_init": {"kind": "uniform", "low": -2, "high": 0}},
    "exploration": {"epsilon": 0.5},
    "episodes": 50,
    "seeds": 2,
}

FROZEN_LAKE = {
    "name": "export-lake",
    "env": {"id": "FrozenLake-v1", "is_slippery": False, "max_episode_steps": 100},
    "features": {"kind": "discrete"},
    "learner": {"kind": "tabular", "alpha": 0.5, "gamma": 0.9, "q_init": {"kind": "uniform", "low": 0, "high": 0.01}},
    "exploration": {"epsilon": 0.3},
    "episodes": 50,
    "seeds": 2,
}

CART_POLE = {
    "name": "export-pole",
    "env": {"id": "CartPole-v1", "max_episode_steps": 50},
    "features": {"kind": "random_units", "scales": [2.0, 0.5], "units_per_scale": 10, "activation": "cos"},
    "learner": {"kind": "linear", "alpha": 0.01, "gamma": 0.99},
    "exploration": {"epsilon": 0.1},
    "episodes": 30,
    "seeds": 1,
    "grid": {"features.activation": ["cos", "sigmoid", "tanh"]},
}


def _run(tmp_path_factory, study: dict, name: str) -> Path:
    directory = tmp_path_factory.mktemp("export") / name
    tdlab.run(copy.deepcopy(study)).save(directory, plots=False)
    return directory


@pytest.fixture(scope="module")
def car_run(tmp_path_factory):
    return _run(tmp_path_factory, MOUNTAIN_CAR, "car")


@pytest.fixture(scope="module")
def lake_run(tmp_path_factory):
    return _run(tmp_path_factory, FROZEN_LAKE, "lake")


@pytest.fixture(scope="module")
def pole_run(tmp_path_factory):
    return _run(tmp_path_factory, CART_POLE, "pole")


@pytest.fixture(scope="module")
def car_file(car_run, tmp_path_factory):
    path = tmp_path_factory.mktemp("policy") / "car.json"
    export_policy(car_run, 1, path)
    return path


def floats(observation) -> list[float]:
    return [float(v) for v in observation]


# ----------------------------------------------------------------------------- same choices as tdlab


def bin_edge_values(low: float, high: float, n: int) -> list[float]:
    """Every bin edge, its neighbouring floats, the bounds, and values well outside them."""
    span = high - low
    values = {low, high, low - span, high + span, low - 1e6, high + 1e6, -0.0, 0.0}
    for k in range(n + 1):
        for edge in (low + k * span / n, low + (k / n) * span, k * (span / n) + low):
            values.update({edge, np.nextafter(edge, -np.inf), np.nextafter(edge, np.inf)})
    return sorted(float(v) for v in values)


def test_bins_policy_chooses_exactly_what_the_agent_chooses(car_run, car_file):
    policy = Policy.load(car_file)
    low, high, bins = MOUNTAIN_CAR["features"]["low"], MOUNTAIN_CAR["features"]["high"], MOUNTAIN_CAR["features"]["bins"]
    per_dim = [bin_edge_values(lo, hi, n) for lo, hi, n in zip(low, high, bins)]
    edges = [list(obs) for obs in itertools.product(*per_dim)]
    rng = np.random.default_rng(0)
    spread = rng.uniform(np.array(low) - 0.5 * (np.array(high) - np.array(low)),
                         np.array(high) + 0.5 * (np.array(high) - np.array(low)), size=(3000, 2))
    observations = edges + spread.tolist()
    assert len(observations) > 5_000
    for agent in (0, 1):
        trained = load_agent(car_run, agent)
        policy = Policy.load(car_file) if agent == 1 else Policy.from_dict(policy_dict(trained))
        lo, hi, count = np.array(low, float), np.array(high, float), np.array(bins, np.int64)
        for obs in observations:
            x = np.array(obs, dtype=np.float64)
            assert policy.state_index(obs) == bin_index(x, lo, hi, count), obs
            assert policy.q_values(obs) == trained.q_values(x).tolist(), obs  # bit for bit
            assert policy.act(obs) == trained.act(x), obs


def synthetic_bins_policy(bins, low, high) -> Policy:
    n_states = int(np.prod(bins))
    return Policy.from_dict({
        "format": "tdlab-policy", "version": 1, "tdlab_version": "0", "env_id": "none", "study": "grid", "agent": 0,
        "observation": [f"d{j}" for j in range(len(bins))], "n_actions": 1, "action_names": ["only"],
        "features": {"kind": "bins", "bins": bins, "low": low, "high": high},
        "q_table": [[float(s)] for s in range(n_states)],
    })


@pytest.mark.parametrize("bins, low, high", [
    ([3, 3, 3, 5, 2], [0.0, 0.0, 0.0, 0.0, -90.0], [300.0, 300.0, 300.0, 500.0, 180.0]),  # thresholds on round numbers
    ([7, 1, 13], [-0.3, 2.0, -1e-3], [0.4, 2.5, 1e-3]),
    ([10, 6], [-1.2, -0.09], [4.0, 0.09]),
])
def test_state_index_is_tdlabs_bin_index_on_edges(bins, low, high):
    policy = synthetic_bins_policy(bins, low, high)
    per_dim = [bin_edge_values(lo, hi, n) + [float(v) for v in np.arange(0, 501, 50)] for lo, hi, n in zip(low, high, bins)]
    rng = np.random.default_rng(len(bins))
    lo, hi, count = np.array(low, float), np.array(high, float), np.array(bins, np.int64)
    for _ in range(4000):
        obs = [float(rng.choice(values)) for values in per_dim]
        assert policy.state_index(obs) == bin_index(np.array(obs), lo, hi, count), obs
        assert policy.q_values(obs) == [float(policy.state_index(obs))]


def test_bins_policy_on_the_environments_own_float32_observations(car_run, car_file):
    trained, policy = load_agent(car_run, 1), Policy.load(car_file)
    env = trained.make_env()
    obs, _ = env.reset(seed=3)
    rng = np.random.default_rng(3)
    for _ in range(1500):
        assert obs.dtype == np.float32
        assert policy.act(obs) == trained.act(obs)  # a numpy float32 array is accepted as is
        assert policy.q_values(obs) == trained.q_values(obs).tolist()
        obs, _, terminated, truncated, _ = env.step(int(rng.integers(3)))
        if terminated or truncated:
            obs, _ = env.reset()
    env.close()


def test_discrete_policy_matches_on_every_state(lake_run, tmp_path):
    for agent in (0, 1):
        trained = load_agent(lake_run, agent)
        path = tmp_path / f"lake{agent}.json"
        policy = export_policy(lake_run, agent, path)
        assert policy.kind == "discrete" and policy.n_states == 16 and policy.observation_names == ["state"]
        assert policy.action_names == ["action 0", "action 1", "action 2", "action 3"]
        for s in range(16):
            assert policy.q_values(s) == trained.q_values(s).tolist()
            assert policy.act(s) == trained.act(s) == policy.act([s]) == policy.act(np.int64(s))
        for bad in (16, -1, True, 3.0, "3", [1, 2], None):
            with pytest.raises(ObservationError, match="observation"):
                policy.act(bad)


def test_linear_policy_agrees_with_the_agent_up_to_near_ties(pole_run, tmp_path):
    """cos and the vectorised dot product differ from tdlab's by ~1e-16: actions agree off near-ties."""
    rng = np.random.default_rng(1)
    scale = np.array([2.4, 3.0, 0.21, 3.5])
    observations = np.concatenate([rng.uniform(-1, 1, size=(3000, 4)) * scale,
                                   rng.uniform(-10, 10, size=(500, 4)) * scale,  # far outside the usual range
                                   np.zeros((1, 4))])
    for agent, activation in enumerate(CART_POLE["grid"]["features.activation"]):
        trained = load_agent(pole_run, agent)
        assert trained.study.features.activation == activation
        policy = export_policy(pole_run, agent, tmp_path / f"pole{agent}.json")
        assert policy.kind == "random_units" and policy.activation == activation and policy.n_features == 20
        assert policy.observation_names[2] == "pole angle θ (rad)"
        assert policy.action_names == ["push left", "push right"]
        tolerance = 1e-12 * (1.0 + np.abs(trained.w).sum(axis=1).max())
        near_ties = 0
        for obs in observations:
            expected = trained.q_values(obs)
            got = policy.q_values(obs.tolist())
            np.testing.assert_allclose(got, expected, rtol=0, atol=tolerance)
            if abs(expected[0] - expected[1]) <= 2 * tolerance:
                near_ties += 1
                continue
            assert policy.act(obs) == trained.act(obs), (activation, obs)
        assert near_ties <= 2, "the weights are far from zero: near-ties should be rare"
        assert np.abs(trained.w).max() > 1e-3, "the agent learned something"


def test_extreme_activation_arguments_do_not_overflow(pole_run, tmp_path):
    for agent in (1, 2):  # sigmoid, tanh: math.exp would raise OverflowError where numpy gives inf
        trained = load_agent(pole_run, agent)
        policy = export_policy(pole_run, agent, tmp_path / f"p{agent}.json")
        obs = [1e4, -1e4, 1e4, -1e4]
        x = policy.features(obs)
        assert all(math.isfinite(v) and -1.0 <= v <= 1.0 for v in x)
        assert policy.act(obs) == trained.act(np.array(obs))


# ----------------------------------------------------------------------------- standard library only


RUNTIME = Path(runtime.__file__)


def test_runtime_imports_only_the_standard_library():
    tree = ast.parse(RUNTIME.read_text(encoding="utf-8"))
    # `runtime.py drive` hands over to the drive loop: the standard-library-only package beside it
    # (tdlab/device, copied as device/; tests/test_drive_device.py checks that package's imports).
    (drive,) = [node for node in tree.body if isinstance(node, ast.FunctionDef) and node.name == "drive"]
    tree.body.remove(drive)
    assert {n.module for n in ast.walk(drive) if isinstance(n, ast.ImportFrom)} == {"tdlab.device.drive",
                                                                                    "device.drive"}
    modules = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            modules.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, "no relative imports"
            modules.add(node.module.split(".")[0])
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
            assert node.func.id not in ("__import__", "exec", "eval"), "no hidden imports"
    assert modules, "the AST walk found the imports"
    assert modules <= set(sys.stdlib_module_names) | {"__future__"}, modules
    assert modules <= {"__future__", "array", "json", "math", "operator", "os", "re", "reprlib", "sys"}, modules  # all since 3.0


def old_python() -> str | None:
    """An old CPython (3.8, the device side's oldest claimed version) if the machine has one (pyenv or PATH)."""
    candidates = sorted(glob.glob(str(Path.home() / ".pyenv/versions/3.8*/bin/python"))) + [shutil.which("python3.8")]
    for candidate in filter(None, candidates):
        try:
            version = subprocess.run([candidate, "-I", "-S", "-c", "import sys; print(sys.version_info[:2])"],
                                     capture_output=True, text=True, timeout=30).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            continue
        if version == "(3, 8)":  # a pyenv shim of a version that is not selected fails here
            return candidate
    return None


#: The interpreters the standard-library runtime is run under: this one, and CPython 3.8.
INTERPRETERS = ["this-python", "python3.8"]


def interpreter(name: str) -> str:
    """The executable of one of :data:`INTERPRETERS`; a missing 3.8 skips (fails under TDLAB_REQUIRE_ALL=1)."""
    if name == "this-python":
        return sys.executable
    return require(old_python(), "CPython 3.8 (the device side's oldest claimed Python)",
                   "pyenv install 3.8, or a python3.8 on PATH")


@pytest.mark.parametrize("which", INTERPRETERS)
def test_runtime_runs_alone_without_site_packages(which, car_run, car_file, lake_run, pole_run, tmp_path):
    python = interpreter(which)
    shutil.copy(RUNTIME, tmp_path / "runtime.py")
    shutil.copy(car_file, tmp_path / "car.json")
    export_policy(lake_run, 0, tmp_path / "lake.json")
    export_policy(pole_run, 0, tmp_path / "pole.json")
    car, lake, pole = load_agent(car_run, 1), load_agent(lake_run, 0), load_agent(pole_run, 0)
    car_obs, pole_obs = [-0.5234, 0.0123], [0.01, -0.2, 0.03, 0.4]

    def run(*args):
        result = subprocess.run([python, "-I", "-S", *args], cwd=tmp_path, capture_output=True, text=True,
                                timeout=120)
        assert result.returncode == 0, result.stderr
        return result.stdout

    # As a script: prints the action's index and name.
    expected = car.act(np.array(car_obs))
    assert run("runtime.py", "car.json", *map(repr, car_obs)) == f"{expected}\t{['left', 'none', 'right'][expected]}\n"
    assert run("runtime.py", "lake.json", "4").split("\t")[0] == str(lake.act(4))
    # As a module: no numpy (nor tdlab) gets imported, and every kind of policy acts like tdlab.
    code = (
        "import sys; sys.path.insert(0, '.'); import runtime\n"
        f"car = runtime.Policy.load('car.json'); print(car.act({car_obs!r}), car.q_values({car_obs!r}))\n"
        "print(runtime.Policy.load('lake.json').act(4))\n"
        f"print(runtime.Policy.load('pole.json').act({pole_obs!r}))\n"
        "print(sorted(m for m in ('numpy', 'tdlab', 'numba') if m in sys.modules))\n"
        "print(sys.version_info[:2])\n"
    )
    lines = run("-c", code).splitlines()
    assert lines[0] == f"{expected} {car.q_values(np.array(car_obs)).tolist()!r}"
    assert lines[1] == str(lake.act(4))
    assert lines[2] == str(pole.act(np.array(pole_obs)))
    assert lines[3] == "[]"
    assert tuple(int(v) for v in lines[4].strip("()").split(",")) >= (3, 8)


def test_runtime_script_reports_bad_input_with_status_2(car_file, tmp_path):
    result = subprocess.run([sys.executable, "-I", "-S", str(RUNTIME), str(car_file), "0.1"], capture_output=True,
                            text=True)
    assert result.returncode == 2 and "expected 2 values" in result.stderr
    (tmp_path / "bad.json").write_text("{}")
    result = subprocess.run([sys.executable, "-I", "-S", str(RUNTIME), str(tmp_path / "bad.json"), "0.1", "0"],
                            capture_output=True, text=True)
    assert result.returncode == 2 and "format" in result.stderr


# ----------------------------------------------------------------------------- the file


def test_the_file_is_versioned_and_floats_round_trip_exactly(car_run, car_file):
    data = json.loads(car_file.read_text())
    trained = load_agent(car_run, 1)
    assert data["format"] == "tdlab-policy" and data["version"] == 1
    assert data["tdlab_version"] == tdlab.__version__
    assert (data["env_id"], data["study"], data["agent"]) == ("MountainCar-v0", "export-car", 1)
    assert data["observation"] == ["position (m)", "velocity (m/step)"]
    assert data["n_actions"] == 3 and data["action_names"] == ["left", "none", "right"]
    assert data["features"] == {"kind": "bins", "bins": [20, 20], "low": [-1.2, -0.07], "high": [0.6, 0.07]}
    table = np.array(data["q_table"])
    assert table.shape == (400, 3)
    assert np.array_equal(table, trained.w.T)  # exact, state-major
    assert "weights" not in data
    car_file.read_text(encoding="ascii")  # plain ASCII


def test_policy_attributes(car_file):
    policy = Policy.load(car_file)
    assert policy.action_names == ["left", "none", "right"]
    policy.action_names.append("oops")
    assert policy.n_actions == 3 and len(policy.action_names) == 3  # a copy each time
    assert policy.bins == [20, 20] and policy.n_states == 400 and policy.obs_dim == 2
    assert "400 states" in repr(policy)


def test_bad_observations_are_refused_clearly(car_file):
    policy = Policy.load(car_file)
    cases = [([0.1], "expected 2 values"), ([0.1, 0.2, 0.3], "expected 2 values"),
             ([float("nan"), 0.0], r"observation\[0\] \(position \(m\)\): must be finite"),
             ([0.0, float("inf")], r"observation\[1\].*finite"), ([0.0, -np.inf], r"observation\[1\].*finite"),
             (["0.1", 0.0], r"observation\[0\].*not a number"), ([0.0, None], r"observation\[1\].*not a number"),
             (0.5, "sequence of 2 numbers"), ("ab", "expected 2 values"), ([0.0, [1.0]], r"observation\[1\]")]
    for observation, message in cases:
        with pytest.raises(ObservationError, match=message):
            policy.act(observation)
        with pytest.raises(ValueError):
            policy.q_values(observation)


def write(path: Path, data) -> Path:
    path.write_text(json.dumps(data) if not isinstance(data, str) else data)
    return path


def broken(base: dict, change) -> dict:
    data = copy.deepcopy(base)
    change(data)
    return data


def _set(keys, value):
    def change(data):
        target = data
        for key in keys[:-1]:
            target = target[key]
        target[keys[-1]] = value
    return change


def _delete(*keys):
    def change(data):
        target = data
        for key in keys[:-1]:
            target = target[key]
        del target[keys[-1]]
    return change


def test_malformed_tabular_files_are_refused_naming_the_field(car_file, tmp_path):
    base = json.loads(car_file.read_text())
    cases = [
        (_set(["format"], "tdlab-policies"), r"format: expected 'tdlab-policy'"),
        (_delete("format"), r"format: missing"),
        (_set(["version"], 2), r"version: this runtime reads version 1 \(got 2\)"),
        (_set(["version"], True), r"version"),
        (_set(["version"], "1"), r"version"),
        (_delete("q_table"), r"q_table: missing"),
        (_delete("features"), r"features: missing"),
        (_delete("features", "kind"), r"features\.kind: missing"),
        (_delete("features", "low"), r"features\.low: missing"),
        (_delete("action_names"), r"action_names: missing"),
        (_delete("observation"), r"observation: missing"),
        (_delete("n_actions"), r"n_actions: missing"),
        (_delete("env_id"), r"env_id: missing"),
        (_delete("agent"), r"agent: missing"),
        (_set(["agent"], -1), r"agent: must be at least 0"),
        (_set(["n_actions"], True), r"n_actions: must be an integer"),
        (_set(["n_actions"], 2), r"action_names: has 3 entries but n_actions is 2"),
        (_set(["action_names"], ["left", "none", 3]), r"action_names\[2\]: must be a string"),
        (_set(["observation"], ["position"]), r"observation: names 1 dimensions but features\.bins has 2"),
        (_set(["observation"], []), r"observation: must not be empty"),
        (_set(["features", "kind"], "cmac"), r"features\.kind: must be one of bins, discrete, random_units"),
        (_set(["features"], [1, 2]), r"features: must be an object"),
        (_set(["features", "low"], [-1.2]), r"features\.low: has 1 entries but features\.bins has 2"),
        (_set(["features", "high"], [0.6, 0.07, 1.0]), r"features\.high: has 3 entries but features\.bins has 2"),
        (_set(["features", "bins"], [20, 20, 1]), r"features\.low: has 2 entries but features\.bins has 3"),
        (_set(["features", "bins"], [20, 0]), r"features\.bins\[1\]: must be at least 1"),
        (_set(["features", "bins"], [20, 20.0]), r"features\.bins\[1\]: must be an integer"),
        (_set(["features", "high"], [-1.2, 0.07]), r"features\.high\[0\]: must be greater than features\.low\[0\]"),
        (_set(["features", "low"], [-1.2, "x"]), r"features\.low\[1\]: must be a number"),
        (_set(["features", "bins"], [20, 19]), r"q_table: has 400 entries but the features give 380 states \(20 x 19"),
        (lambda d: d["q_table"].pop(), r"q_table: has 399 entries but the features give 400 states"),
        (lambda d: d["q_table"][7].pop(), r"q_table\[7\]: has 2 values but n_actions is 3"),
        (_set(["q_table", 5], "row"), r"q_table\[5\]: must be a list"),
        (_set(["q_table", 5, 1], "1.0"), r"q_table\[5\]\[1\]: must be a number"),
        (_set(["q_table", 5, 1], None), r"q_table\[5\]\[1\]: must be a number"),
        (_set(["q_table"], {}), r"q_table: must be a list"),
        (_set(["weights"], [[0.0]]), r"weights: a bins policy has q_table, not weights"),
    ]
    for i, (change, message) in enumerate(cases):
        path = write(tmp_path / f"bad{i}.json", broken(base, change))
        with pytest.raises(PolicyError, match=message):
            Policy.load(path)
        with pytest.raises(PolicyError, match=re.escape(str(path))):  # the file is named too
            Policy.load(path)
    Policy.load(write(tmp_path / "extra.json", broken(base, _set(["notes"], "ignored"))))  # unknown keys: fine
    Policy.load(write(tmp_path / "ints.json", broken(base, _set(["q_table", 0], [0, -1, 2]))))  # integers are numbers


def test_non_finite_values_and_bad_json_are_refused(car_file, tmp_path):
    text = car_file.read_text()
    lines = text.splitlines()
    start = lines.index('  "q_table": [')
    for token in ("NaN", "Infinity", "-Infinity", "1e999"):
        edited = list(lines)
        edited[start + 3] = f"    [{token}, 0.0, 0.0],"
        path = write(tmp_path / "nonfinite.json", "\n".join(edited))
        with pytest.raises(PolicyError, match=r"q_table\[2\]\[0\]: must be a finite number"):
            Policy.load(path)
    data = json.loads(text)
    data["features"]["low"][1] = float("nan")
    with pytest.raises(PolicyError, match=r"features\.low\[1\]: must be a finite number"):
        Policy.load(write(tmp_path / "low.json", json.dumps(data)))
    for bad_text, message in [("{not json", "not valid JSON"), (text[:-20], "not valid JSON"), ("", "not valid JSON"),
                              ("[1, 2]", "top level must be a JSON object"), ("null", "top level")]:
        with pytest.raises(PolicyError, match=message):
            Policy.load(write(tmp_path / "bad.json", bad_text))
    with pytest.raises(PolicyError, match="cannot read the policy file"):
        Policy.load(tmp_path / "missing.json")
    (tmp_path / "binary.json").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(PolicyError, match="binary.json"):
        Policy.load(tmp_path / "binary.json")
    assert issubclass(PolicyError, ValueError) and issubclass(ObservationError, ValueError)


def test_malformed_linear_and_discrete_files_are_refused(pole_run, lake_run, tmp_path):
    export_policy(pole_run, 0, tmp_path / "pole.json")
    export_policy(lake_run, 0, tmp_path / "lake.json")
    pole = json.loads((tmp_path / "pole.json").read_text())
    lake = json.loads((tmp_path / "lake.json").read_text())
    assert len(pole["weights"]) == 2 and len(pole["weights"][0]) == 20
    assert len(pole["features"]["W"]) == 20 and len(pole["features"]["W"][0]) == 4 and len(pole["features"]["b"]) == 20
    cases = [
        (pole, lambda d: d["features"]["W"][2].pop(), r"features\.W\[2\]: has 3 values but observation names 4"),
        (pole, lambda d: d["features"]["b"].pop(), r"features\.b: has 19 entries but features\.W has 20 units"),
        (pole, _set(["features", "W"], []), r"features\.W: must not be empty"),
        (pole, _delete("features", "W"), r"features\.W: missing"),
        (pole, _set(["features", "activation"], "relu"), r"features\.activation: must be one of cos, sigmoid, tanh"),
        (pole, lambda d: d["weights"][1].pop(), r"weights\[1\]: has 19 values but features\.W has 20 units"),
        (pole, lambda d: d["weights"].pop(), r"weights: has 1 entries but n_actions is 2"),
        (pole, _delete("weights"), r"weights: missing"),
        (pole, _set(["q_table"], [[0.0, 0.0]]), r"q_table: a random_units policy has weights, not q_table"),
        (pole, _set(["weights", 0, 3], 1e999), r"weights\[0\]\[3\]: must be a finite number"),
        (lake, _set(["features", "n_states"], 15), r"q_table: has 16 entries but the features give 15 states"),
        (lake, _set(["features", "n_states"], 0), r"features\.n_states: must be at least 1"),
        (lake, _set(["observation"], ["row", "column"]), r"observation: a discrete policy observes one state"),
    ]
    for i, (base, change, message) in enumerate(cases):
        path = write(tmp_path / f"bad{i}.json", broken(base, change))
        with pytest.raises(PolicyError, match=message):
            Policy.load(path)


# ----------------------------------------------------------------------------- the command


def _listing(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_export_command_writes_the_policy_and_reports_it(car_run, tmp_path):
    out = tmp_path / "deep" / "policy.json"
    result = runner.invoke(app, ["export", str(car_run), "--agent", "0", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert str(out) in result.output and "400 states (20 × 20 bins)" in result.output
    assert "3 actions: left, none, right" in result.output
    policy = Policy.load(out)
    assert policy.agent == 0 and _listing(out.parent) == ["policy.json"], "no temporary file is left"
    trained = load_agent(car_run, 0)
    assert policy.q_values([-0.5, 0.01]) == trained.q_values(np.array([-0.5, 0.01])).tolist()


def test_export_command_reports_linear_policies(pole_run, tmp_path):
    result = runner.invoke(app, ["export", str(pole_run), "--agent", "2", "--out", str(tmp_path / "p.json")])
    assert result.exit_code == 0, result.output
    assert "20 random tanh units × 2 actions: push left, push right" in result.output


def test_export_command_refuses_bad_input_and_writes_nothing(car_run, tmp_path):
    not_a_run = tmp_path / "empty"
    not_a_run.mkdir()
    cases = [
        ([str(not_a_run), "--agent", "0", "--out", str(tmp_path / "a.json")], str(not_a_run)),
        ([str(tmp_path / "nowhere"), "--agent", "0", "--out", str(tmp_path / "a.json")], "not a tdlab run folder"),
        ([str(car_run), "--agent", "2", "--out", str(tmp_path / "a.json")], r"--agent: 2 is out of range"),
        ([str(car_run), "--agent", "-1", "--out", str(tmp_path / "a.json")], r"--agent: -1 is out of range"),
        ([str(car_run), "--agent", "0", "--out", str(tmp_path / "a.txt")], r"a\.txt.*\.json"),
        ([str(car_run), "--agent", "0", "--out", str(tmp_path / "a")], r"--out .*a: .*\.json"),
        ([str(car_run), "--agent", "0", "--out", str(not_a_run)], r"empty"),
        ([str(car_run), "--agent", "0", "--out", str(tmp_path / "d.json" / "x.json")], None),
    ]
    (tmp_path / "d.json").write_text("a file, not a folder")
    before = _listing(tmp_path)
    for args, message in cases:
        result = runner.invoke(app, ["export", *args])
        assert result.exit_code == 2, (args, result.output)
        assert "error:" in result.output and "Traceback" not in result.output
        if message:
            assert re.search(message, result.output.replace("\n", "")), (message, result.output)
        assert _listing(tmp_path) == before, args
        assert _listing(not_a_run) == []


def test_an_existing_file_is_refused_without_force(car_run, tmp_path):
    out = tmp_path / "policy.json"
    out.write_text("keep me")
    result = runner.invoke(app, ["export", str(car_run), "--agent", "1", "--out", str(out)])
    assert result.exit_code == 2 and "--force" in result.output and str(out) in result.output.replace("\n", "")
    assert out.read_text() == "keep me"
    with pytest.raises(tdlab.UserError, match="--force"):
        export_policy(car_run, 1, out)
    forced = runner.invoke(app, ["export", str(car_run), "--agent", "1", "--out", str(out), "--force"])
    assert forced.exit_code == 0, forced.output
    assert Policy.load(out).agent == 1 and _listing(tmp_path) == ["policy.json"]


def test_a_diverged_agent_is_not_exported(tmp_path):
    study = {**copy.deepcopy(CART_POLE), "grid": {}, "learner": {"kind": "linear", "alpha": 50.0, "gamma": 0.99}}
    tdlab.run(study).save(tmp_path / "run", plots=False)
    with pytest.raises(tdlab.UserError, match="diverged"):
        export_policy(tmp_path / "run", 0, tmp_path / "p.json")
    assert not (tmp_path / "p.json").exists()


def test_values_far_outside_the_bounds_fall_into_the_edge_bins():
    """Both tdlab and the runtime clip before converting to an integer (no int64 overflow)."""
    import numpy as np

    from tdlab.features.bins import bin_index

    low, high, count = np.array([-1.2, -0.07]), np.array([0.6, 0.07]), np.array([20, 20])
    assert bin_index(np.array([1e30, 1e30]), low, high, count) == 399
    assert bin_index(np.array([-1e30, 1e30]), low, high, count) == 19
