"""The command line answers at once: ``tdlab --help``, ``tdlab presets`` and a refused input load no heavy library.

Each case runs in a fresh interpreter (what is loaded depends on the whole
process), and asserts which modules are loaded when the command has answered,
never how long it took (``benchmarks/bench_cli_startup.py`` measures the CPU
seconds).  Also: ``import tdlab`` stays light, yet numba's cache folder is
tdlab's and Gymnasium knows tdlab's environments, whichever is imported first.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from conftest import tiny_linear_study

#: What only work needs: none of it may be loaded by a command that only answers or refuses.
HEAVY = ("numba", "pandas", "pyarrow", "matplotlib", "scipy", "gymnasium", "tdlab.engine.build", "tdlab.engine.agents",
         "tdlab.api")

PROBE = """
import json, sys
watched = json.loads(sys.argv[2])
sys.argv = ["tdlab"] + json.loads(sys.argv[1])
import tdlab.cli
try:
    tdlab.cli.main()
except SystemExit as exc:
    status = exc.code
else:
    status = 0
heavy = [name for name in watched if name in sys.modules]
print("PROBE " + json.dumps({"status": status, "heavy": heavy}))
"""


def probe(args: list[str], cwd: Path) -> dict:
    """Run the CLI with ``args`` in a fresh interpreter; its exit status and the heavy modules it loaded."""
    done = subprocess.run([sys.executable, "-c", PROBE, json.dumps(args), json.dumps(HEAVY)], cwd=cwd,
                          capture_output=True, text=True, timeout=120)
    lines = [line for line in done.stdout.splitlines() if line.startswith("PROBE ")]
    assert lines, done.stdout + done.stderr
    return json.loads(lines[-1][len("PROBE "):])


@pytest.mark.parametrize("args", [["--help"], ["presets"], ["run", "--help"], ["plot", "--help"]],
                         ids=["help", "presets", "run-help", "plot-help"])
def test_help_and_presets_load_no_heavy_library(args, tmp_path):
    result = probe(args, tmp_path)
    assert result["status"] in (0, None)
    assert result["heavy"] == []


def refused_inputs(tmp_path: Path) -> dict[str, list[str]]:
    (tmp_path / "boolean.yaml").write_text(yaml.safe_dump(tiny_linear_study(episodes=True)))
    (tmp_path / "unknown-key.yaml").write_text(yaml.safe_dump(tiny_linear_study(learner={"kind": "linear",
                                                                                         "alhpa": 0.1})))
    (tmp_path / "not-yaml.yaml").write_text("episodes: [1, 2\n")
    (tmp_path / "unknown-env.yaml").write_text(yaml.safe_dump(tiny_linear_study(env={"id": "NoSuchEnv-v0"})))
    good = tmp_path / "good.yaml"
    good.write_text(yaml.safe_dump(tiny_linear_study()))
    searched = tmp_path / "search.yaml"
    searched.write_text(yaml.safe_dump({**tiny_linear_study(grid={}),
                                        "search": {"exploration.epsilon": {"low": 0.0, "high": 2.0}}}))
    tune_out = ["--trials", "4", "--out", str(tmp_path / "tuned")]
    return {
        "tune without a search section": ["tune", str(good), *tune_out],
        "tune with a range beyond a key's bounds": ["tune", str(searched), *tune_out],
        "tune with an unknown objective": ["tune", str(searched), *tune_out, "--objective", "reward"],
        "tune with an unknown sampler": ["tune", str(searched), *tune_out, "--sampler", "bayes"],
        "missing file": ["run", str(tmp_path / "missing.yaml")],
        "unknown preset": ["run", "no-such-preset"],
        "boolean for a number": ["run", str(tmp_path / "boolean.yaml")],
        "unknown key": ["run", str(tmp_path / "unknown-key.yaml")],
        "not YAML": ["run", str(tmp_path / "not-yaml.yaml")],
        "bad --set": ["run", str(good), "--set", "learner.alpha=fast"],
        "--out is the current folder": ["run", str(good), "--out", "."],
        "bad --engine": ["run", str(good), "--engine", "gpu"],
        "bad --threads": ["run", str(good), "--threads", "0"],
        "bad --executor": ["run", str(good), "--executor", "cloud"],
        "--shards without ray": ["run", str(good), "--shards", "2"],
        "plot of no run folder": ["plot", str(tmp_path)],
        # Sized from the table of compiled environments, without their kernels:
        "too much memory (seeds)": ["run", "cartpole-exploration", "--seeds", "100000000"],
        "too much memory (a table of 10¹² states)": ["run", "cartpole-exploration", "--seeds", "1", "--set",
                                                     "features.bins=[1000, 1000, 1000, 1000]"],
        "too many steps": ["run", str(good), "--set", "env.max_episode_steps=1000000000000000"],
        "--engine compiled for an id without a kernel": ["run", str(tmp_path / "unknown-env.yaml"), "--engine",
                                                         "compiled"],
    }


def test_a_refused_input_is_answered_before_any_heavy_library_loads(tmp_path):
    for what, args in refused_inputs(tmp_path).items():
        result = probe(args, tmp_path)
        assert result["status"] == 2, what
        assert result["heavy"] == [], what
    assert not (tmp_path / "runs").exists()


def test_an_unknown_env_id_is_refused_with_gymnasium_alone(tmp_path):
    """An id that is none of tdlab's compiled environments is looked up in Gymnasium's registry: nothing more."""
    (tmp_path / "unknown-env.yaml").write_text(yaml.safe_dump(tiny_linear_study(env={"id": "NoSuchEnv-v0"})))
    result = probe(["run", str(tmp_path / "unknown-env.yaml")], tmp_path)
    assert result["status"] == 2
    assert result["heavy"] == ["gymnasium"]
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize("study, overrides", [
    ("cartpole-exploration", {"seeds": 100_000_000}),
    ("cartpole-exploration", {"seeds": 1, "features.bins": [1000, 1000, 1000, 1000]}),
    ("tiny", {"env.max_episode_steps": 10**15}),
    ("tiny", {"env": {"id": "NoSuchEnv-v0"}}),
    ("tiny", {"env": {"id": "tdlab/Chain-v0", "n_states": 10**13}, "learner.kind": "tabular", "features": None}),
])
def test_the_early_refusal_is_the_one_prepare_gives(study, overrides, tmp_path, monkeypatch):
    """The command line refuses before the engine loads with the message of the API's full check."""
    # A fixed memory limit: the available memory, which the message quotes, changes between two reads.
    monkeypatch.setenv("TDLAB_MEMORY_LIMIT", "16GiB")
    from typer.testing import CliRunner

    from tdlab.api import prepare
    from tdlab.cli import app
    from tdlab.errors import UserError
    from tdlab.excerpt import shorten_message

    if study == "tiny":
        raw = tiny_linear_study()
        for key, value in overrides.items():
            if value is None:
                raw.pop(key)
            elif "." in key:
                raw[key.split(".")[0]][key.split(".")[1]] = value
            else:
                raw[key] = value
        raw.pop("grid")
        (tmp_path / "study.yaml").write_text(yaml.safe_dump(raw))
        study, overrides = str(tmp_path / "study.yaml"), {}
    with pytest.raises(UserError) as refused:
        prepare(study, set=overrides)
    args = ["run", study, "--out", str(tmp_path / "run")]
    args += [f"--set={key}={json.dumps(value)}" for key, value in overrides.items()]
    result = CliRunner().invoke(app, args, env={"COLUMNS": "1000"})
    assert result.exit_code == 2, result.output
    assert " ".join(result.output.split()) == " ".join(f"error: {shorten_message(str(refused.value))}".split())


def test_the_table_of_compiled_environments_says_what_their_kernel_modules_say():
    """The light table (read before the kernels load) and each kernel module agree on its sizes."""
    from importlib import import_module

    from tdlab.envs import shapes
    from tdlab.envs.compiled import COMPILED_ENVS

    for env_id, spec in COMPILED_ENVS.items():
        module = import_module(spec.module)
        assert spec.stats == tuple(module.STATS), env_id
        assert spec.n_actions == getattr(module, "N_ACTIONS", spec.n_actions), env_id
        if spec.obs_dim_of is None:
            assert spec.obs_dim == module.OBS_DIM, env_id
        assert callable(getattr(module, spec.make_params)), env_id
    assert COMPILED_ENVS["tdlab/CollisionAvoidance-v0"].obs_dim == len(import_module("tdlab.envs.robot").THESIS_RAYS) + 2
    assert shapes.cliff_walking_states({}) == import_module("tdlab.envs.cliff_walking").N_CELLS
    assert shapes.maximization_bias_states({}) == import_module("tdlab.envs.maximization_bias").N_OBSERVATIONS


def test_importing_tdlab_is_light_and_sets_numba_cache_and_gymnasium_ids_whatever_comes_first(tmp_path):
    check = """
import json, os, sys
order = sys.argv[1]
if order == "numba-first":
    import numba, gymnasium
import tdlab
light = not any(m in sys.modules for m in ("numba", "gymnasium", "pandas", "matplotlib"))
import numba, gymnasium
print(json.dumps({"light": light, "cache": numba.config.CACHE_DIR,
                  "registered": "tdlab/MountainCarHills-v0" in gymnasium.envs.registry,
                  "fingerprint": tdlab._compile_cache.SOURCE_FINGERPRINT, "run": callable(tdlab.run)}))
"""
    env = {k: v for k, v in __import__("os").environ.items() if k != "NUMBA_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(tmp_path / "cache")
    for order in ("tdlab-first", "numba-first"):
        done = subprocess.run([sys.executable, "-c", check, order], capture_output=True, text=True, timeout=120,
                              env=env)
        assert done.returncode == 0, done.stderr
        seen = json.loads(done.stdout.strip().splitlines()[-1])
        assert seen["light"] == (order == "tdlab-first")
        assert seen["registered"] and seen["run"]
        assert seen["cache"].startswith(str(tmp_path / "cache" / "tdlab" / "numba-"))
        assert seen["cache"].endswith(seen["fingerprint"])
    # A folder the user chose holds the same keyed folder: a kernel of another tdlab source is never loaded.
    done = subprocess.run([sys.executable, "-c", check, "numba-first"], capture_output=True, text=True, timeout=120,
                          env={**env, "NUMBA_CACHE_DIR": str(tmp_path / "mine")})
    seen = json.loads(done.stdout.strip().splitlines()[-1])
    assert seen["cache"].startswith(str(tmp_path / "mine" / "numba-")) and seen["cache"].endswith(seen["fingerprint"])
