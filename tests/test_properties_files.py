"""Property tests (Hypothesis) over the files the runtime reads: arena maps and exported policies.

Every generated file, valid or not (edited maps and policies, random
structures, random bytes), is either read or refused with one short
:class:`UserError` / :class:`PolicyError`; a map that is read drives the
robot environment, and a policy that is read acts (or refuses the
observation with :class:`ObservationError`).  Nothing else escapes.
"""

from __future__ import annotations

import contextlib
import copy
import io
import json
import math
import tempfile
from importlib import resources
from pathlib import Path

import gymnasium as gym
import yaml
from hypothesis import given
from hypothesis import strategies as st

import tdlab  # noqa: F401 - registers the environments
from tdlab import runtime
from tdlab.envs.arena import load_arena
from tdlab.errors import UserError
from tdlab.excerpt import MAX_MESSAGE
from tdlab.runtime import ObservationError, Policy, PolicyError

from test_properties_cli import SCALARS, VALUES, set_path  # noqa: F401

THESIS = yaml.safe_load(resources.files("tdlab.envs").joinpath("maps", "thesis.yaml").read_text())
MAP_PATHS = ["arena", "arena.width", "arena.height", "walls", "walls.0", "walls.3.2", "walls.7", "target",
             "target.0", "target.3", "target_point", "target_point.1", "start", "start.x", "start.heading", "car",
             "car.width", "extra"]


@st.composite
def map_files(draw):
    """(suffix, bytes): the thesis map with edits, a random structure, or random bytes; as YAML or JSON."""
    suffix = draw(st.sampled_from([".yaml", ".json"]))
    kind = draw(st.sampled_from(["edited", "edited", "edited", "random", "bytes"]))
    if kind == "bytes":
        return suffix, draw(st.binary(max_size=200))
    if kind == "random":
        data = draw(VALUES)
    else:
        data = copy.deepcopy(THESIS)
        for _ in range(draw(st.integers(1, 3))):
            set_path(data, draw(st.sampled_from(MAP_PATHS)), draw(VALUES), delete=draw(st.booleans()))
    if suffix == ".json":
        return suffix, json.dumps(data, default=str).encode()
    return suffix, yaml.safe_dump(data, allow_unicode=True).encode()


def short_refusal(exc: Exception) -> None:
    message = str(exc)
    assert message and "\n" not in message and len(message) <= MAX_MESSAGE, message


@given(map_files())
def test_a_generated_map_is_read_and_drives_the_robot_or_is_refused_shortly(case):
    suffix, content = case
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / f"map{suffix}"
        path.write_bytes(content)
        try:
            arena = load_arena(path)
        except UserError as exc:
            short_refusal(exc)
            assert str(exc).startswith("env.map: ") or str(exc).startswith(f"map {path}"), str(exc)
            return
        try:
            env = gym.make("tdlab/CollisionAvoidance-v0", map=str(path), max_episode_steps=5)
        except UserError as exc:  # a map can be well formed and still unusable (e.g. too many walls)
            short_refusal(exc)
            return
        obs, _ = env.reset(seed=0)
        for action in (0, 1, 2, 0, 0):
            obs, reward, terminated, truncated, _ = env.step(action)
            assert math.isfinite(float(reward))
            if terminated or truncated:
                break
        env.close()
        assert arena.width > 0 and arena.height > 0


def tabular_policy() -> dict:
    return {"format": "tdlab-policy", "version": 1, "tdlab_version": "0.1.0", "env_id": "MountainCar-v0",
            "study": "s", "label": "l", "agent": 0, "observation": ["position", "velocity"], "n_actions": 2,
            "action_names": ["left", "right"],
            "features": {"kind": "bins", "bins": [2, 2], "low": [-1.2, -0.07], "high": [0.6, 0.07]},
            "q_table": [[0.0, 1.0], [1.0, 0.0], [0.5, 0.5], [0.0, 0.0]]}


def linear_policy() -> dict:
    data = tabular_policy()
    del data["q_table"]
    data["features"] = {"kind": "random_units", "activation": "tanh", "W": [[1.0, 2.0], [0.5, -1.0], [3.0, 0.0]],
                        "b": [0.0, 1.0, 2.0]}
    data["weights"] = [[0.1, 0.2, 0.3], [-0.1, 0.0, 0.4]]
    return data


def discrete_policy() -> dict:
    data = tabular_policy()
    data["observation"] = ["state"]
    data["features"] = {"kind": "discrete", "n_states": 3}
    data["q_table"] = [[0.0, 1.0], [1.0, 0.0], [2.0, 2.0]]
    return data


POLICY_PATHS = ["format", "version", "tdlab_version", "env_id", "study", "label", "agent", "observation",
                "observation.0", "n_actions", "action_names", "action_names.1", "features", "features.kind",
                "features.bins", "features.bins.0", "features.low.1", "features.high", "features.n_states",
                "features.activation", "features.W", "features.W.0", "features.W.1.1", "features.b", "features.b.2",
                "q_table", "q_table.0", "q_table.2.1", "weights", "weights.1", "weights.0.2", "extra"]
OBSERVATIONS = st.one_of(st.lists(SCALARS, max_size=4), SCALARS,
                         st.lists(st.floats(-1e6, 1e6), min_size=1, max_size=3))


@st.composite
def policy_files(draw):
    kind = draw(st.sampled_from(["edited", "edited", "edited", "random", "bytes"]))
    if kind == "bytes":
        return draw(st.binary(max_size=200))
    if kind == "random":
        data = draw(VALUES)
    else:
        data = draw(st.sampled_from([tabular_policy, linear_policy, discrete_policy]))()
        for _ in range(draw(st.integers(0, 3))):
            set_path(data, draw(st.sampled_from(POLICY_PATHS)), draw(VALUES), delete=draw(st.booleans()))
    return json.dumps(data, default=str).encode()


@given(policy_files(), OBSERVATIONS)
def test_a_generated_policy_file_acts_or_is_refused_shortly(content, observation):
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "policy.json"
        path.write_bytes(content)
        try:
            policy = Policy.load(path)
        except PolicyError as exc:
            assert str(exc).startswith(str(path)), str(exc)
            short_refusal(exc)
            return
        try:
            action = policy.act(observation)
        except ObservationError as exc:
            short_refusal(exc)
        else:
            assert isinstance(action, int) and 0 <= action < policy.n_actions
        # The command-line entry point of the runtime: status 0 or 2, never an exception.
        args = [str(path)] + [str(v) for v in (observation if isinstance(observation, list) else [observation])]
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()) as err:
            status = runtime.main(args)
        assert status in (0, 2), err.getvalue()
