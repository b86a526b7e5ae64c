"""Export a trained agent's greedy policy as a self-contained JSON file.

>>> from tdlab.export import export_policy
>>> policy = export_policy("runs/mountaincar", 3, "policy.json")
>>> policy.act([-0.5, 0.01])           # a tdlab.runtime.Policy read back from the file

The file's format is documented in :mod:`tdlab.runtime`, the one-file,
standard-library-only reader meant to be copied next to it onto a small
computer.  Every float is written with ``repr``, so the Q-table or weights
round-trip exactly.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from tdlab.agent import TrainedAgent, load_agent
from tdlab.envs.labels import action_names, observation_labels
from tdlab.errors import UserError
from tdlab.experiment.config import BinsFeatures, DenseFeatures, DiscreteFeatures, TilesFeatures
from tdlab.features import normalize
from tdlab.results import rundir
from tdlab import out_files, runtime

SUFFIX = ".json"


def policy_dict(trained: TrainedAgent) -> dict:
    """The ``tdlab-policy`` mapping (format version 1) of a trained agent's greedy policy."""
    from tdlab._version import __version__

    study = trained.study
    features = study.features
    w = np.asarray(trained.w, dtype=np.float64)
    if w.ndim != 2 or w.shape[0] < 1:
        raise UserError(f"agent {trained.index}: its learned values have shape {w.shape}, not (actions, states)")
    if not np.isfinite(w).all():
        raise UserError(f"agent {trained.index}: its learned values hold NaN or infinite numbers (it diverged); "
                        "there is no policy to export")
    n_actions, width = w.shape
    data: dict = {
        "format": runtime.FORMAT,
        "version": runtime.VERSION,
        "tdlab_version": __version__,
        "env_id": study.env.id,
        "study": study.name,
        "label": trained.label,
        "agent": int(trained.index),
    }
    if isinstance(features, BinsFeatures):
        if width != features.n_states:
            raise UserError(f"agent {trained.index}: its Q-table has {width} states but the bins give "
                            f"{features.n_states}")
        observation = observation_labels(study.env.id, len(features.bins))
        described = {"kind": "bins", "bins": [int(n) for n in features.bins],
                     "low": [float(v) for v in features.low], "high": [float(v) for v in features.high]}
    elif isinstance(features, DiscreteFeatures):
        observation = ["state"]
        described = {"kind": "discrete", "n_states": int(width)}
    elif isinstance(features, TilesFeatures):
        observation, described = _tiles_description(trained, width)
    else:
        assert isinstance(features, DenseFeatures)
        dense = trained._featurize.agent.dense
        matrix = np.asarray(dense.W, dtype=np.float64)
        unit_b = np.asarray(dense.b, dtype=np.float64)
        if matrix.ndim != 2 or matrix.shape[0] != width or unit_b.shape != (width,):
            raise UserError(f"agent {trained.index}: its features (matrix {matrix.shape}, offsets {unit_b.shape}) "
                            f"do not match its {width} weights per action")
        observation = observation_labels(study.env.id, matrix.shape[1])
        described = _dense_description(features, dense, matrix, unit_b)
    data.update({
        "observation": list(observation),
        "n_actions": int(n_actions),
        "action_names": list(action_names(study.env.id, n_actions)),
        "features": described,
    })
    if study.learner.kind == "linear":
        data["weights"] = w.tolist()
    else:
        data["q_table"] = w.T.tolist()  # state-major: q_table[s][a] = w[a, s]
    return data


def _tiles_description(trained: TrainedAgent, width: int) -> tuple[list, dict]:
    """The observation names and ``features`` mapping of a tile-coded policy: the learned IHT in index order."""
    agent = trained._featurize.agent
    coding = agent.tile_coding
    size = agent.iht_keys.shape[0]
    if width != size:
        raise UserError(f"agent {trained.index}: its {width} weights per action do not match its index hash "
                        f"table of {size} tiles")
    count = int(agent.iht_counts[0])
    described = {"kind": "tiles", "tilings": int(coding.tilings), "tiles": [int(k) for k in coding.tiles],
                 "low": [float(v) for v in coding.low], "high": [float(v) for v in coding.high],
                 "iht_size": int(size), "coordinates": agent.iht_keys[:count].tolist(),
                 "overfull": int(agent.iht_counts[1])}
    return list(observation_labels(trained.study.env.id, agent.obs_dim)), described


def _dense_description(features, dense, matrix: np.ndarray, unit_b: np.ndarray) -> dict:
    """The ``features`` mapping of a linear policy: the family's matrix, and its scaling if it has one."""
    if features.kind == "random_units":
        described = {"kind": "random_units", "activation": features.activation,
                     "W": matrix.tolist(), "b": unit_b.tolist()}
        if dense.unit_scale != 1.0:
            described["scale"] = float(dense.unit_scale)
    elif features.kind == "polynomial":
        described = {"kind": "polynomial", "exponents": matrix.tolist()}
    elif features.kind == "fourier":
        described = {"kind": "fourier", "coefficients": matrix.tolist()}
    else:
        described = {"kind": "rbf", "centres": matrix.tolist(), "widths": [float(v) for v in dense.widths]}
    if dense.norm_kind != normalize.NONE:  # a random-units policy of Study 1 keeps the file it always had
        described["normalize"] = {"kind": features.normalize.kind,
                                  "shift": [float(v) for v in dense.norm_shift],
                                  "scale": [float(v) for v in dense.norm_scale]}
    return described


def dumps(data: dict) -> str:
    """JSON text of a policy mapping: one key per line, one table row per line, floats exact."""

    def encode(value, indent: str) -> str:
        inner = indent + "  "
        if isinstance(value, dict):
            items = [f"{inner}{json.dumps(k)}: {encode(v, inner)}" for k, v in value.items()]
            return "{\n" + ",\n".join(items) + "\n" + indent + "}"
        if isinstance(value, list) and value and all(isinstance(v, list) for v in value):
            return "[\n" + ",\n".join(inner + encode(v, inner) for v in value) + "\n" + indent + "]"
        return json.dumps(value, allow_nan=False, ensure_ascii=True)

    return encode(data, "") + "\n"


def check_out_file(out_path: str | Path, force: bool = False) -> Path:
    """Refuse an ``--out`` that is not a ``.json`` file name, or that exists (unless ``force``)."""
    return out_files.check_out_file(out_path, (SUFFIX,), "a policy file", force)


def write_atomically(path: Path, text: str) -> None:
    """Write the (ASCII) policy text whole or not at all (see :func:`tdlab.out_files.write_atomically`)."""
    out_files.write_atomically(path, text, encoding="ascii")


def export_policy(run_dir: str | Path, agent: int, out_path: str | Path, force: bool = False) -> runtime.Policy:
    """Write agent ``agent`` of ``run_dir`` as a policy file; return the :class:`tdlab.runtime.Policy` written.

    Bad input (not a run folder, an agent out of range or diverged, an out file
    that is not ``.json`` or already exists without ``force``) raises
    :class:`UserError` before anything is written.
    """
    path = check_out_file(out_path, force)
    trained = load_agent(run_dir, agent)
    agents = pd.read_csv(Path(run_dir) / rundir.AGENTS_FILE)
    row = agents.loc[agents["agent"] == agent]
    if "diverged_episode" in row and row["diverged_episode"].notna().any():
        episode = int(row["diverged_episode"].iloc[0])
        raise UserError(f"--agent {agent}: this agent diverged (episode {episode}); its values are not a usable "
                        "policy, choose another agent")
    data = policy_dict(trained)
    text = dumps(data)
    # Never write a file the runtime would refuse, nor one that does not round-trip exactly.
    try:
        parsed = json.loads(text)
        policy = runtime.Policy.from_dict(parsed, str(path))
    except (ValueError, runtime.PolicyError) as exc:  # pragma: no cover - a bug, not bad input
        raise RuntimeError(f"tdlab export produced a policy the runtime refuses: {exc}") from exc
    if parsed != data:  # pragma: no cover
        raise RuntimeError("tdlab export: the policy does not round-trip through JSON exactly")
    try:
        write_atomically(path, text)
    except OSError as exc:
        raise UserError(f"--out {path}: cannot write the file ({exc.strerror or exc})") from exc
    return policy
