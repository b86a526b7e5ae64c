"""Property tests (Hypothesis) over the study schema and the CLI.

Generated studies and ``--set`` values, valid and invalid: each either runs at
a tiny size (a complete run folder) or exits with status 2 and one short
message that names a key; never a traceback, never a half-written folder.

Sizes are generated either tiny (a run takes a fraction of a second) or far
beyond any machine (the budget refuses them before allocating), never in
between, so every example is fast.  Examples are derandomised (the same every
run, so CI cannot flake); how many is the profile's (``tests/conftest.py``:
``dev`` 10, CI's ``ci`` 30, ``thorough`` 300 fresh random draws).
"""

from __future__ import annotations

import copy
import os
import re
import tempfile
from pathlib import Path

import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from tdlab.cli import app
from tdlab.excerpt import MAX_MESSAGE
from tdlab.results import rundir

# The settings profile (how many examples) is chosen in conftest.py: HYPOTHESIS_PROFILE=dev (default), ci, thorough.

runner = CliRunner()

BASES = {
    "linear": {"name": "p-linear", "env": {"id": "CartPole-v1", "max_episode_steps": 12},
               "features": {"kind": "random_units", "scales": [1.0], "units_per_scale": 4, "activation": "cos"},
               "learner": {"kind": "linear", "rule": "q_learning", "alpha": 0.01, "gamma": 0.9},
               "exploration": {"epsilon": {"kind": "exponential", "init": 0.2, "factor": 0.9, "min": 0.01}},
               "episodes": 3, "seeds": 2, "test_episodes": 1},
    "bins": {"name": "p-bins", "env": {"id": "CartPole-v0", "max_episode_steps": 12},
             "features": {"kind": "bins", "bins": [2, 2, 2, 2], "low": [-2.4, -3, -0.2, -3], "high": [2.4, 3, 0.2, 3]},
             "learner": {"kind": "tabular", "alpha": 0.1, "gamma": 0.9, "q_init": {"kind": "uniform", "low": -1, "high": 0}},
             "exploration": {"epsilon": {"kind": "glie", "b": 5}}, "episodes": 3, "seeds": 2, "snapshots": [0, "end"]},
    "chain": {"name": "p-chain", "env": {"id": "tdlab/Chain-v0", "n_states": 4, "max_episode_steps": 10},
              "features": {"kind": "discrete"}, "learner": {"kind": "tabular", "rule": "sarsa", "alpha": 0.5, "gamma": 0.9},
              "episodes": 3, "seeds": 2, "grid": {"learner.gamma": [0.5, 0.9]}},
    "car": {"name": "p-car", "env": {"id": "MountainCar-v0", "max_episode_steps": 10, "reward": "shaped"},
            "features": {"kind": "bins", "bins": [3, 3], "low": [-1.2, -0.07], "high": [0.6, 0.07]},
            "learner": {"kind": "tabular", "alpha": 0.1, "gamma": 0.9}, "episodes": 2, "seeds": 1, "test_episodes": 1,
            "snapshots": [0, "half", "end"], "cases": [{"label": "a", "learner.alpha": 0.2}, {"learner.gamma": 0.5}]},
    "robot": {"name": "p-robot", "env": {"id": "tdlab/CollisionAvoidance-v0", "max_episode_steps": 10},
              "features": {"kind": "bins", "preset": "thesis"},
              "learner": {"kind": "tabular", "alpha": {"kind": "decreasing", "value": 0.1}, "gamma": 0.8},
              "exploration": {"epsilon": 0.1}, "episodes": 2, "seeds": 1, "test_episodes": 1},
}

#: Every key the schema knows (and the environments' keyword arguments): a refusal names one of them.
KEY_NAMES = {
    "name", "description", "env", "id", "max_episode_steps", "features", "kind", "scales", "units_per_scale",
    "activation", "bins", "low", "high", "preset", "learner", "rule", "alpha", "gamma", "q_init", "exploration",
    "epsilon", "episodes", "seeds", "seed", "test_episodes", "grid", "cases", "snapshots", "plots", "init",
    "factor", "min", "b", "value", "n", "label", "map", "rays", "ray_range", "ray_step", "speed", "turn",
    "n_states", "goal_reward", "step_reward", "reward", "goal_velocity", "sutton_barto_reward", "--set",
    "--seeds", "--episodes", "reward_move", "reward_target", "reward_wall", "terrain",
}

PATHS = [
    "name", "description", "env", "env.id", "env.max_episode_steps", "env.extra", "env.map", "env.rays",
    "env.n_states", "env.reward", "features", "features.kind", "features.bins", "features.bins.0", "features.low",
    "features.high.1", "features.scales", "features.units_per_scale", "features.activation", "features.preset",
    "learner", "learner.kind", "learner.rule", "learner.alpha", "learner.gamma", "learner.q_init", "exploration",
    "exploration.epsilon", "exploration.epsilon.kind", "exploration.epsilon.init", "episodes", "seeds", "seed",
    "test_episodes", "grid", "grid.learner.alpha", "grid.episodes", "cases", "cases.0", "snapshots", "snapshots.0",
    "plots", "plots.learning_curves", "plots.learning_curves.hue", "plots.window", "plots.value_heatmap.x",
    "unknown_key",
]

#: Sizes are tiny, or far past any machine (refused by the budget), never in between.
HUGE = st.sampled_from([10**16, 10**18, 2**63, 2**64 + 1, 10**30, -(10**30)])
WORDS = st.sampled_from(["CartPole-v1", "MountainCar-v0", "tdlab/Chain-v0", "NoSuch-v9", "FrozenLake-v1", "bins",
                         "random_units", "discrete", "tabular", "linear", "sarsa", "half", "end", "thesis", "cos",
                         "glie", "exponential", "decreasing", "uniform", "constant", "learner.alpha", "grid", "",
                         "../../etc/passwd", "a" * 300, "\u00e9\u4e2d\U0001f600", "[1, 2", "&a *a",
                         "a[/]b", "[bold red]x", "$\\frac{$", "cost $5 $"])  # terminal markup, mathtext
SCALARS = st.one_of(
    st.none(), st.booleans(), st.integers(-3, 5), HUGE,
    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([1e300, -1e300, 5e-324, 0.5, 1.0, 0.0]),
    WORDS, st.text(max_size=12),
)
VALUES = st.recursive(SCALARS, lambda inner: st.one_of(
    st.lists(inner, max_size=4),
    st.dictionaries(st.one_of(WORDS, st.text(max_size=6)), inner, max_size=3),
    st.fixed_dictionaries({"kind": WORDS}, optional={"value": inner, "init": inner, "b": inner, "low": inner,
                                                     "high": inner, "n": inner, "factor": inner}),
), max_leaves=8)


def set_path(data, path: str, value, delete: bool = False) -> None:
    """Set (or delete) ``path`` in nested dicts/lists, creating mappings on the way; a mismatch is left as is."""
    parts = path.split(".")
    if parts[0] == "grid" and len(parts) > 1:
        parts = ["grid", ".".join(parts[1:])]
    node = data
    for part in parts[:-1]:
        if isinstance(node, dict):
            node = node.setdefault(part, {})
        elif isinstance(node, list) and part.isdigit() and int(part) < len(node):
            node = node[int(part)]
        else:
            return
    last = parts[-1]
    if isinstance(node, dict):
        if delete:
            node.pop(last, None)
        else:
            node[last] = value
    elif isinstance(node, list) and last.isdigit() and int(last) < len(node):
        if delete:
            del node[int(last)]
        else:
            node[int(last)] = value


@st.composite
def studies(draw):
    """A tiny valid study, then up to three edits: a key set to any value, or deleted."""
    study = copy.deepcopy(BASES[draw(st.sampled_from(sorted(BASES)))])
    edited = []
    for _ in range(draw(st.integers(0, 3))):
        path = draw(st.sampled_from(PATHS))
        set_path(study, path, draw(VALUES), delete=draw(st.booleans()) and draw(st.booleans()))
        edited.append(path)
    return study, edited, draw(st.booleans())


def user_keys(data, found: set | None = None) -> set:
    """Every mapping key a study holds, at any depth (a refusal may name one the user made up)."""
    found = set() if found is None else found
    if isinstance(data, dict):
        for key, value in data.items():
            found.update(str(key).split("."))
            user_keys(value, found)
    elif isinstance(data, list):
        for value in data:
            user_keys(value, found)
    return found


def check_outcome(result, out: Path, workdir: Path, context, names: set) -> None:
    """The property: exit 0 with a complete folder, or exit 2 with one short message naming a key; nothing else."""
    assert result.exception is None or isinstance(result.exception, SystemExit), (context, repr(result.exception))
    assert result.exit_code in (0, 2), (context, result.exit_code, result.output[-2000:])
    assert "Traceback" not in result.output, (context, result.output[-2000:])
    assert not list(workdir.glob(".*partial*")), "a staging folder was left behind"
    if result.exit_code == 0:
        assert rundir.is_run_folder(out) and (out / rundir.SUMMARY_FILE).is_file(), context
        return
    assert not out.exists(), (context, "a refused run must not leave a folder")
    message = result.output.strip()
    assert message.startswith("error: ") and "\n" not in message, (context, message)
    assert len(message) <= MAX_MESSAGE + len("error: "), (context, message)
    assert re.match(r"error: \S.*?: ", message), (context, "a message starts with where: what", message)
    named = {n for n in KEY_NAMES | names if n.strip()}
    assert any(n in message for n in named) or "study.yaml" in message, (context, message)


def invoke_run(study: dict, args: list[str] = (), plots: bool = False):
    with tempfile.TemporaryDirectory() as folder:
        workdir = Path(folder)
        path = workdir / "study.yaml"
        path.write_text(yaml.safe_dump(study, allow_unicode=True))
        out = workdir / "run"
        result = runner.invoke(app, ["run", str(path), "--out", str(out), *args] + ([] if plots else ["--no-plots"]),
                               env={"COLUMNS": "200"})
        names = user_keys(study) | {part for a in args if "=" in a for part in a.split("=", 1)[0].split(".")}
        check_outcome(result, out, workdir, (study, list(args)), names)
        return result.exit_code


@given(studies())
def test_a_generated_study_runs_or_is_refused_with_one_short_message(case):
    study, _, plots = case
    invoke_run(study, plots=plots)


SET_KEYS = st.one_of(st.sampled_from(PATHS + ["na\udcffme", "learner.\udce9"]),
                     st.text(min_size=1, max_size=15).filter(lambda k: "=" not in k))
SET_TEXT = st.one_of(
    VALUES.map(lambda v: yaml.safe_dump(v, default_flow_style=True, width=10**6).strip().removesuffix("...").strip()),
    st.text(max_size=25),
    st.sampled_from(["&a [*a]", "[&a [1, 2], *a, *a]", "{", "!!python/name:os.system", "1e999", "9" * 5000,
                     "[1000, 1000, 1000, 1000]", "1e300", "-1", ".nan", "~", "{kind: glie, b: -1}",
                     "caf\udce9", "\udcff"]),  # bytes of a shell argument that are not UTF-8
)


@given(st.sampled_from(sorted(BASES)), st.lists(st.tuples(SET_KEYS, SET_TEXT), min_size=1, max_size=3),
       st.lists(st.sampled_from(["--seeds", "--episodes"]), max_size=1),
       st.sampled_from(["-1", "0", "1", "2", "10000000000000", "100000000000000000000"]))
def test_generated_set_values_run_or_are_refused_with_one_short_message(base, assignments, option, number):
    args = [a for key, text in assignments for a in ("--set", f"{key}={text}")]
    if option:
        args += [option[0], number]
    invoke_run(BASES[base], args)


DEGENERATE = st.fixed_dictionaries({
    "learner.alpha": st.sampled_from([1e-300, 0.5, 1.0, 1e300, 1e308]),
    "learner.q_init": st.sampled_from([0.0, 1e308, -1e308, 1e-300]),
    "episodes": st.integers(1, 3), "seeds": st.integers(1, 3), "test_episodes": st.integers(0, 2),
})


@settings(max_examples=int(os.environ.get("TDLAB_PLOT_EXAMPLES", max(3, settings.default.max_examples // 4))))
@given(st.sampled_from(["bins", "car", "robot", "chain"]), DEGENERATE)
def test_degenerate_numbers_still_give_a_complete_folder_with_figures(base, changes):
    args = [a for key, value in changes.items() for a in ("--set", f"{key}={value!r}")]
    assert invoke_run(BASES[base], args, plots=True) == 0
