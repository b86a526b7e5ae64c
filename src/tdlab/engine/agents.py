"""Agents: one configuration and one seed, with their initial learned state.

Building an agent draws its random parameters (features, Q₀) from its own
initialisation stream, so the python path and the compiled engine start every
agent from the same weights.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tdlab.engine.records import EpisodeLog  # noqa: F401  (the log's home before records streamed)
from tdlab.features import tiles
from tdlab.features.dense import KIND_CODE as DENSE_KINDS, DenseMap, draw_dense_map
from tdlab.features.random_units import ACTIVATION_CODE
from tdlab.streams import STREAM_EVAL, init_generator, kernel_state


@dataclass
class Agent:
    """One member of the population and everything it learns or draws with."""

    index: int
    seed_index: int
    #: The configuration it runs (a :class:`tdlab.experiment.study.Configuration`, read by attribute: the engine
    #: imports nothing of the study schema, which sits above it; ``docs/design.md``).
    configuration: Any
    n_actions: int
    obs_dim: int
    #: Weights w[a, i] (linear) or the table Q stored action-major as w[a, s]; double Q-learning's Q1.
    w: np.ndarray
    rng: np.ndarray  # xoshiro256** state of the acting stream
    unit_W: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    unit_b: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: Snapshot label → copy of ``w`` taken before that training episode.
    snapshots: dict[str, np.ndarray] = field(default_factory=dict)
    #: xoshiro256** state of the evaluation episodes' stream (``evaluation``).
    eval_rng: np.ndarray = field(default_factory=lambda: np.ones(4, dtype=np.uint64))
    #: Double Q-learning's second estimate Q2, shaped like ``w`` (else empty); the agent acts on ``w + w2``.
    w2: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    #: N(s, a), shaped like ``w``, for the visit-count step size (else empty).
    visits: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    #: The dense feature map's scaling, widths, output factor and per-feature step sizes (linear learners).
    dense: DenseMap | None = None
    #: Tile coding's index hash table (learned state, see :mod:`tdlab.features.tiles`; empty without tiles):
    #: ``iht_keys[i]`` the coordinates of tile i, ``iht_slots`` the open-addressing table of rows (−1 empty),
    #: ``iht_counts`` = [tuples stored, overfull lookups].
    iht_keys: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), dtype=np.int64))
    iht_slots: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    iht_counts: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    #: How observations become tiles3's floats (fixed by the study; tile-coded linear learners only).
    tile_coding: tiles.TileCoding | None = None

    @property
    def n_episodes(self) -> int:
        """Engine episodes: training, evaluation and test."""
        return self.study.engine_episodes

    @property
    def acting_w(self) -> np.ndarray:
        """The values the agent acts on: ``w``, or double Q-learning's ``Q1 + Q2`` (a new array)."""
        return self.w + self.w2 if self.w2.size else self.w

    def take_snapshots(self, episode: int, w: np.ndarray | None = None) -> None:
        """Store ``w`` (default: the agent's own) under every snapshot label due at ``episode``.

        Double Q-learning's snapshot is the sum Q1 + Q2 (``w`` given is Q1, the agent's ``w2`` Q2).
        """
        for label, due in self.study.snapshot_moments():
            if due == episode:
                first = self.w if w is None else w
                self.snapshots[label] = first + self.w2 if self.w2.size else np.array(first, copy=True)

    @property
    def study(self):
        return self.configuration.study

    @property
    def activation_code(self) -> int:
        features = self.study.features
        return ACTIVATION_CODE[features.activation] if features.kind == "random_units" else 0


def observation_bounds(study) -> tuple[np.ndarray, np.ndarray, np.dtype]:
    """``(low, high, dtype)`` of the study's observation space (a 1-D Box), for ``features.normalize``."""
    import gymnasium as gym

    from tdlab.engine.python_runner import make_env
    from tdlab.errors import UserError

    key = (study.env.id, repr(sorted(study.env_kwargs().items())), study.env.max_episode_steps)
    if key not in _BOUNDS:
        env = make_env(study)
        try:
            space = env.observation_space
        finally:
            env.close()
        if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
            raise UserError(f"features.normalize: {study.env.id} has a {space} observation space, not a 1-D Box")
        _BOUNDS[key] = (np.array(space.low, dtype=np.float64), np.array(space.high, dtype=np.float64), space.dtype)
    return _BOUNDS[key]


_BOUNDS: dict[tuple, tuple[np.ndarray, np.ndarray, np.dtype]] = {}


def n_table_states(features, n_discrete: int | None) -> int:
    """Number of rows of a table for these features (bins or a Discrete space)."""
    if features.kind == "bins":
        return features.n_states
    assert n_discrete is not None
    return n_discrete


def make_agent(index: int, seed_index: int, configuration, obs_dim: int, n_actions: int,
               n_discrete: int | None = None, w_out: np.ndarray | None = None,
               visits_out: np.ndarray | None = None, w2_out: np.ndarray | None = None) -> Agent:
    """Draw agent ``index`` (seed ``seed_index`` of ``configuration``) ready to learn.

    With ``w_out`` (and ``visits_out`` for visit counts) the agent's table or
    weights are written into that array, a row of its population's block (see
    :func:`tdlab.engine.build_agents`), instead of an array of its own;
    ``w2_out`` likewise for double Q-learning's second estimate, which starts
    as the first does (zero, the constant ``q_init``, or its own uniform draw
    after Q1's).
    """
    agent = _make_agent(index, seed_index, configuration, obs_dim, n_actions, n_discrete, w_out, visits_out)
    if configuration.study.learner.rule == "double_q":
        q_init = configuration.study.learner.q_init
        if getattr(q_init, "kind", None) == "uniform":  # else a number
            # Q2 continues the initialisation stream after Q1 (only tabular learners draw Q₀).
            rng = init_generator(configuration.study.seed, seed_index)
            rng.uniform(q_init.low, q_init.high, size=agent.w.shape)
            second = rng.uniform(q_init.low, q_init.high, size=agent.w.shape)
        else:
            second = np.full(agent.w.shape, q_init if configuration.study.learner.kind == "tabular" else 0.0)
        agent.w2 = _into(w2_out, second)
    return agent


def _make_agent(index, seed_index, configuration, obs_dim, n_actions, n_discrete, w_out, visits_out) -> Agent:
    study = configuration.study
    rng = init_generator(study.seed, seed_index)
    features = study.features
    eval_rng = kernel_state(study.seed, seed_index, STREAM_EVAL)
    if features.kind == "tiles":
        coding = tiles.tile_coding(features, obs_dim, lambda: observation_bounds(study))
        keys, slots, counts = tiles.new_table(features.iht_size, obs_dim)
        w = _into(w_out, np.zeros((n_actions, features.iht_size)))  # tiles3's indices are the columns of w
        return Agent(index, seed_index, configuration, n_actions, obs_dim, w, kernel_state(study.seed, seed_index),
                     eval_rng=eval_rng, iht_keys=keys, iht_slots=slots, iht_counts=counts, tile_coding=coding)
    if features.kind in DENSE_KINDS:
        dense = draw_dense_map(study, obs_dim, rng, lambda: observation_bounds(study))
        w = _into(w_out, np.zeros((n_actions, dense.n_features)))
        return Agent(index, seed_index, configuration, n_actions, obs_dim, w, kernel_state(study.seed, seed_index),
                     dense.W, dense.b, eval_rng=eval_rng, dense=dense)
    shape = (n_actions, n_table_states(features, n_discrete))
    q_init = study.learner.q_init
    if getattr(q_init, "kind", None) == "uniform":  # else a number
        w = _into(w_out, rng.uniform(q_init.low, q_init.high, size=shape))
    else:
        w = _into(w_out, np.full(shape, q_init, dtype=np.float64))
    visits = (_into(visits_out, np.zeros(shape)) if getattr(study.learner.alpha, "kind", None) == "visits"
              else np.zeros((0, 0)))
    return Agent(index, seed_index, configuration, n_actions, obs_dim, w, kernel_state(study.seed, seed_index),
                 eval_rng=eval_rng, visits=visits)


def _into(out: np.ndarray | None, values: np.ndarray) -> np.ndarray:
    """``values``, or ``out`` holding them (the agent's row of its population's block)."""
    if out is None:
        return values
    out[...] = values
    return out
