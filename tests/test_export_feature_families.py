"""Policies with the textbook's feature families and a scaled observation run in the standard-library runtime."""

import json
import subprocess

import numpy as np
import pytest

import tdlab
from tdlab.agent import load_agent
from tdlab.export import export_policy
from tdlab.runtime import Policy, PolicyError

from test_export_runtime import INTERPRETERS, interpreter

STUDY = {
    "name": "families", "env": {"id": "MountainCar-v0", "max_episode_steps": 400},
    "features": {"kind": "fourier", "order": 3},
    "learner": {"kind": "linear", "alpha": 0.02, "gamma": 1.0},
    "exploration": {"epsilon": 0.0}, "episodes": 15, "seeds": 1, "seed": 5, "test_episodes": 1,
    "cases": [
        {"label": "fourier", "features": {"kind": "fourier", "order": 3, "step_sizes": "inverse_norm"}},
        {"label": "fourier-independent", "features": {"kind": "fourier", "order": 5, "coupling": "independent"}},
        {"label": "polynomial", "features": {"kind": "polynomial", "order": 3}},
        {"label": "rbf", "features": {"kind": "rbf", "centres": [7, 6], "width": [0.3, 0.4]}},
        {"label": "rbf-sampler", "learner.alpha": 0.01,
         "features": {"kind": "random_units", "rbf_sampler_scale": True,
                      "normalize": {"kind": "standardize", "samples": 1000}}},
    ],
}
KINDS = ["fourier", "fourier", "polynomial", "rbf", "random_units"]


@pytest.fixture(scope="module")
def families_run(tmp_path_factory):
    directory = tmp_path_factory.mktemp("families") / "run"
    tdlab.run(STUDY).save(directory, plots=False)
    return directory


def test_the_runtime_chooses_what_the_trained_agent_chooses(families_run, tmp_path):
    rng = np.random.default_rng(2)
    observations = np.column_stack([rng.uniform(-1.3, 0.7, 3000), rng.uniform(-0.08, 0.08, 3000)])
    for agent, kind in enumerate(KINDS):
        trained = load_agent(families_run, agent)
        policy = export_policy(families_run, agent, tmp_path / f"p{agent}.json")
        assert policy.kind == kind and policy.n_features == trained.w.shape[1]
        assert np.abs(trained.w).max() > 1e-3, "the agent learned something"
        tolerance = 1e-12 * (1.0 + np.abs(trained.w).sum(axis=1).max())
        near_ties = 0
        for obs in observations:
            expected = trained.q_values(obs)
            got = policy.q_values(obs.tolist())
            np.testing.assert_allclose(got, expected, rtol=0, atol=tolerance)
            top = np.sort(expected)[-2:]
            if top[1] - top[0] <= 2 * tolerance:
                near_ties += 1
                continue
            assert policy.act(obs.tolist()) == trained.act(obs), (kind, obs)
        assert near_ties <= 3
        # A greedy episode driven by the runtime is the agent's own.
        env = trained.make_env()
        G_agent, t_agent = trained.run_episode(env, seed=11)
        obs, _ = env.reset(seed=11)
        t = 0
        while True:
            obs, _, terminated, truncated, _ = env.step(policy.act([float(v) for v in obs]))
            t += 1
            if terminated or truncated:
                break
        assert t == t_agent


def test_the_file_names_its_scaling_and_a_bad_one_is_refused(families_run, tmp_path):
    export_policy(families_run, 4, tmp_path / "sampler.json")
    data = json.loads((tmp_path / "sampler.json").read_text())
    assert data["features"]["normalize"]["kind"] == "standardize"
    assert data["features"]["scale"] == pytest.approx(np.sqrt(2 / 100))
    export_policy(families_run, 3, tmp_path / "rbf.json")
    rbf = json.loads((tmp_path / "rbf.json").read_text())
    assert rbf["features"]["widths"] == [0.3, 0.4] and len(rbf["features"]["centres"]) == 42
    assert rbf["features"]["normalize"]["kind"] == "bounds"
    for change, message in [
        (lambda d: d["features"]["normalize"].update(kind="minmax"), r"features\.normalize\.kind: must be one of"),
        (lambda d: d["features"]["normalize"]["scale"].__setitem__(0, 0.0), r"features\.normalize\.scale\[0\]"),
        (lambda d: d["features"]["widths"].pop(), r"features\.widths: has 1 entries"),
        (lambda d: d["features"].pop("centres"), r"features\.centres: missing"),
        (lambda d: d["weights"][0].pop(), r"weights\[0\]: has 41 values but features\.centres has 42 rows"),
    ]:
        bad = json.loads(json.dumps(rbf))
        change(bad)
        with pytest.raises(PolicyError, match=message):
            Policy.from_dict(bad)
    poly = json.loads(json.dumps(json.loads((tmp_path / "sampler.json").read_text())))
    poly["features"] = {"kind": "polynomial", "exponents": [[0, 0.5]] * 100}
    poly["weights"] = [row[:100] for row in poly["weights"]]
    with pytest.raises(PolicyError, match=r"features\.exponents\[0\]\[1\]: must be a whole number"):
        Policy.from_dict(poly)


@pytest.mark.parametrize("which", INTERPRETERS)
def test_the_runtime_alone_acts_like_tdlab_for_every_family_without_numpy(which, families_run, tmp_path):
    python = interpreter(which)
    import tdlab.runtime as module

    (tmp_path / "runtime.py").write_text(open(module.__file__).read())
    observations = [[-0.5, 0.01], [-1.1, -0.06], [0.45, 0.03], [0.2, -0.07]]
    expected = []
    for agent in range(len(KINDS)):
        export_policy(families_run, agent, tmp_path / f"p{agent}.json")
        trained = load_agent(families_run, agent)
        expected.append([trained.act(np.array(obs)) for obs in observations])
    code = ("import sys; sys.path.insert(0, '.'); import runtime\n"
            f"print([[runtime.Policy.load('p{{}}.json'.format(k)).act(o) for o in {observations!r}] "
            f"for k in range({len(KINDS)})])\n"
            "print(sorted(m for m in ('numpy', 'tdlab', 'numba') if m in sys.modules))\n")
    done = subprocess.run([python, "-I", "-S", "-c", code], cwd=tmp_path, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert lines[0] == repr(expected)
    assert lines[1] == "[]"
