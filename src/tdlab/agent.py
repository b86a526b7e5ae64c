"""Reload a trained agent from a run folder and act with it.

>>> from tdlab.agent import load_agent
>>> agent = load_agent("runs/mountaincar", 3)
>>> env = agent.make_env(render_mode="rgb_array")
>>> obs, _ = env.reset(seed=0)
>>> action = agent.act(obs)            # greedy: argmax_a q(obs, a), lowest index on ties

The agent's weights (or Q-table) and random features come from
``learned.npz``; its configuration is recovered from ``config.yaml`` and
``agents.csv``, so nothing is retrained.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
from numba import njit

from tdlab.engine.agents import Agent, observation_bounds
from tdlab.streams import init_generator
from tdlab.engine.python_runner import Featurizer, make_env
from tdlab.errors import UserError
from tdlab.experiment.config import DenseFeatures, Study, TilesFeatures
from tdlab.features import tiles
from tdlab.features.dense import draw_dense_map
from tdlab.experiment.study import expand
from tdlab.learners import sparse_linear, td
from tdlab.results import rundir
from tdlab.results.results import Results


@njit(cache=True)
def tile_values_at(w, observations, F, idx, out):
    """``out[n, a] = q(observations[n], a)`` for each row: its active tiles looked up (never inserted), then summed.

    ``F`` is the tiles encoder's tuple (:func:`tdlab.features.tiles.encode`)
    and ``idx`` an int64 scratch of ``tilings`` entries.  One compiled loop
    over the rows calls, row by row, the functions of the python path's
    one-observation call (so the values are the same), without a Python call
    per observation (a cost-to-go grid has thousands).  It lives here, above
    the encoder and the learner it joins: parts never import one another.
    """
    for n in range(observations.shape[0]):
        tiles.encode(observations[n], F, idx, False)
        sparse_linear.values(w, idx, out[n])


@dataclass
class TrainedAgent:
    """A trained agent: its settings, learned weights, and a greedy policy."""

    index: int
    study: Study
    label: str
    w: np.ndarray
    _featurize: Featurizer

    def q_values(self, observation) -> np.ndarray:
        """``q(s, a)`` for every action ``a`` at observation ``s``."""
        q = np.zeros(self.w.shape[0])
        coding = self._featurize.tile_coding
        if coding is not None:  # the active tiles, looked up without changing the learned table
            idx = np.zeros(coding.tilings, dtype=np.int64)
            self._featurize(observation, idx, insert=False)
            sparse_linear.values(self.w, idx, q)
            return q
        x = np.zeros(self.w.shape[1] if self.study.learner.kind == "linear" else 1)
        s = self._featurize(observation, x)
        if self.study.learner.kind == "linear":
            td.linear_q(self.w, x, q)
        else:
            td.tabular_q(self.w, s, q)
        return q

    def q_values_many(self, observations) -> np.ndarray:
        """``q(s, a)`` for each row ``s`` of ``observations`` (N × observation size): an N × actions array.

        Row ``n`` equals ``q_values(observations[n])``.  A tile-coded agent's
        rows go through one compiled loop (:func:`tile_values_at`),
        the others through :meth:`q_values` row by row.
        """
        observations = np.ascontiguousarray(observations, dtype=np.float64)
        if observations.ndim != 2:
            raise ValueError(f"observations: expected an N × observation-size array, got shape {observations.shape}")
        coding = self._featurize.tile_coding
        if coding is None:
            return np.array([self.q_values(row) for row in observations]).reshape(len(observations), self.w.shape[0])
        q = np.zeros((len(observations), self.w.shape[0]))
        tile_values_at(self.w, observations, self._featurize.tiles_encoder(),
                       np.zeros(coding.tilings, dtype=np.int64), q)
        return q

    def act(self, observation) -> int:
        """The greedy action: the lowest index among equal values, the rule of the test phase and the runtime."""
        return int(td.greedy_first(self.q_values(observation)))

    def make_env(self, render_mode: str | None = None) -> gym.Env:
        """The agent's Gymnasium environment, with its step cap and keyword arguments."""
        return make_env(self.study, render_mode=render_mode)

    def run_episode(self, env: gym.Env, seed: int | None = None, on_step=None) -> tuple[float, int]:
        """One greedy episode on ``env``; ``on_step(env)`` is called after reset and every step."""
        obs, _ = env.reset(seed=seed)
        if on_step is not None:
            on_step(env)
        G, t = 0.0, 0
        while True:
            obs, reward, terminated, truncated, _ = env.step(self.act(obs))
            G += float(reward)
            t += 1
            if on_step is not None:
                on_step(env)
            if terminated or truncated:
                return G, t


def load_agent(directory: str | Path, agent: int) -> TrainedAgent:
    """Agent ``agent`` of the run folder ``directory``, ready to act."""
    return trained_agent(Results.load(directory, episodes="lazy"), agent, directory)  # it needs no episode row


def trained_agent(results: Results, agent: int, directory: str | Path = "the run",
                  configurations: list | None = None) -> TrainedAgent:
    """Agent ``agent`` of loaded ``results`` (a run folder's tables), ready to act.

    ``configurations`` is ``expand(results.config)``'s list when the caller has
    it already: expanding a study costs about 20 ms, more than the rest of
    loading an agent, and a figure loads every seed of every configuration.
    """
    n_agents = len(results.agents)
    if isinstance(agent, bool) or not isinstance(agent, (int, np.integer)) or not 0 <= agent < n_agents:
        raise UserError(f"--agent: {agent} is out of range (the run has agents 0 … {n_agents - 1})")
    if f"{agent}/w" not in results.learned:
        raise UserError(f"{directory}: {rundir.LEARNED_FILE} holds no weights for agent {agent}")
    row = results.agents.loc[results.agents["agent"] == agent].iloc[0]
    if configurations is None:
        _, configurations = expand(results.config)
    configuration = configurations[int(row["config"])]
    w = results.learned[f"{agent}/w"]
    unit_W = results.learned.get(f"{agent}/unit_W", np.zeros((0, 0)))
    unit_b = results.learned.get(f"{agent}/unit_b", np.zeros(0))
    study = configuration.study
    dense = None
    if isinstance(study.features, DenseFeatures):
        # The scaling is not stored: draw it again from the agent's initialisation stream (deterministic),
        # then take the family's matrix from the run folder.
        seed_index = int(row["seed"])
        dense = draw_dense_map(study, unit_W.shape[1], init_generator(study.seed, seed_index),
                               lambda: observation_bounds(study))
        if dense.W.shape != unit_W.shape:
            raise UserError(f"{directory}: agent {agent}'s features ({unit_W.shape}) do not match its study's "
                            f"{study.features.kind} features ({dense.W.shape})")
        dense.W, dense.b = unit_W, unit_b
    iht: dict[str, np.ndarray] = {}
    coding = None
    obs_dim = unit_W.shape[1] if dense is not None else 0
    if isinstance(study.features, TilesFeatures):
        iht = _tile_table(results, agent, study.features, w, directory)
        obs_dim = iht["iht_keys"].shape[1] - 1
        coding = tiles.tile_coding(study.features, obs_dim, lambda: observation_bounds(study))
    shell = Agent(index=agent, seed_index=int(row["seed"]), configuration=configuration, n_actions=w.shape[0],
                  obs_dim=obs_dim, w=w, rng=np.ones(4, dtype=np.uint64),
                  unit_W=unit_W, unit_b=unit_b, dense=dense, tile_coding=coding, **iht)
    return TrainedAgent(index=agent, study=configuration.study, label=configuration.label, w=w,
                        _featurize=Featurizer(shell))


def _tile_table(results: Results, agent: int, features, w: np.ndarray, directory) -> dict[str, np.ndarray]:
    """Agent ``agent``'s index hash table from ``learned.npz``, checked against its study and weights."""
    names = ("iht_keys", "iht_slots", "iht_counts")
    missing = [name for name in names if f"{agent}/{name}" not in results.learned]
    if missing:
        raise UserError(f"{directory}: {rundir.LEARNED_FILE} holds no tile-coding table for agent {agent} "
                        f"(missing {', '.join(missing)})")
    table = {name: np.ascontiguousarray(results.learned[f"{agent}/{name}"], dtype=np.int64) for name in names}
    keys, slots, counts = table["iht_keys"], table["iht_slots"], table["iht_counts"]
    size = features.iht_size
    if (keys.ndim != 2 or keys.shape[0] != size or keys.shape[1] < 2 or w.shape[1] != size
            or slots.shape != (tiles.slot_capacity(size),) or counts.shape != (2,) or not 0 <= counts[0] <= size):
        raise UserError(f"{directory}: agent {agent}'s tile-coding table (keys {keys.shape}, slots {slots.shape}, "
                        f"counts {counts.shape}) does not match its study's features.iht_size {size}")
    tiles.rebuild_slots(keys, int(counts[0]), slots)  # from the keys: a damaged slots array cannot hang a lookup
    return table
