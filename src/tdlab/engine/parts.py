"""The compiled parts a study's kernel is assembled from, and which parts an agent needs.

A kernel (:mod:`tdlab.engine.loop`) calls five parts, one per role:

====================  ==========================================================  =============================
role                  contract (numba functions; what each returns)                 modules
====================  ==========================================================  =============================
``env``               ``kernel_reset(params, state, obs, rng)``,                  ``tdlab.envs.*``
                      ``kernel_step(params, state, a, obs) -> (R, terminated)``,  (registered in
                      ``kernel_stats_reset(params, state, stats)``,               ``tdlab.envs.compiled``)
                      ``kernel_stats_update(params, state, terminated, stats)``
``scale``             ``scale_obs(obs, N, S) -> s``                               ``tdlab.features.normalize``
``encoder``           ``make_input(w, F, obs_dim) -> x``,                         ``tdlab.features.*``
                      ``encode(s, F, x, learning) -> phi``, ``WRITES_X``
``learner``           ``values(w, phi, L, q)``,                                   ``tdlab.learners.tabular``,
                      ``value(w, a, phi, L)``, ``update(w, a, phi, α, δ, L)``;    ``tdlab.learners.linear``,
                      traces: ``trace_new(w, used) -> Z``, ``trace_clear(Z)``,    ``tdlab.learners.sparse_linear``
                      ``trace_visit(Z, w, a, phi, replacing)``,                   (traces:
                      ``trace_update(w, Z, α, δ, decay, L)``,                     ``tdlab.learners.traces``)
                      ``trace_dutch(Z, w, a, phi, α, decay)``
``rule``              ``rule_scratch(n_actions) -> S``,                           ``tdlab.learners.q_learning``,
                      ``episode_start(trace_clear, S, Z)``,                       ``sarsa``, ``expected_sarsa``,
                      ``rule_values(values, w, R, S, phi, L, q)``,                ``double_q``, ``sarsa_lambda``,
                      ``learn(value, values, update, trace_visit, trace_update,   ``watkins_q``,
                      trace_dutch, w, R, S, Z, L, a, phi, phi_next, q, q_next,    ``true_online_sarsa``
                      a_next, reward, γ, ends, α, ε, rng) -> δ``,
                      ``CHOOSES_NEXT_FIRST``, ``USES_TRACES``
====================  ==========================================================  =============================

``N``, ``F``, ``L`` and ``R`` are the agent's own arrays for its scaling,
encoder, learner and rule (a tuple, maybe empty; the rule's may hold scalars,
e.g. λ).  A rule does the whole update of a transition in ``learn``, with the
learner's functions, which the assembled module passes in as arguments (a
rule module cannot see the combination's bindings); it returns δ, updates
nothing when δ is not finite, and leaves ``q_next`` holding the behaviour's
q(S′, ·) for the updated weights.  ``rule_values`` is the behaviour's q(s, ·)
(double Q-learning's Q1 + Q2).  ``S`` is the rule's scratch and ``Z`` the
learner's eligibility traces (zero-size unless ``USES_TRACES``), both made once
per run and thread and lent to the thread's agents in turn; the rule's
``episode_start`` (called with the learner's ``trace_clear``) resets them at
the start of every episode.  The allocators ``make_input``, ``trace_new`` and
``rule_scratch`` are plain numpy functions, called before the kernel runs
(:func:`tdlab.engine.loop.work_arrays`): compiled, each cost a numba
compilation per kernel for one call per agent.

Each :class:`Part` says which module function fills each name of the
contract and how to stack a population's arrays for it
(``arrays(agents)``: a tuple of arrays with the agent on the first axis);
agent i's tuple is those arrays at ``[i]``.  The python path
(:mod:`tdlab.engine.python_runner`) calls the same functions with one agent's
tuple, so both engines compute the same features, values and updates.

Adding a part: write its numba functions in a module (say ``features/tiles.py``
with ``encode``), add a :class:`Part` to the role's table below, and make
:func:`parts_of` choose it for the studies that ask for it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import import_module
from typing import Callable

import numpy as np

from tdlab.envs.compiled import COMPILED_ENVS
from tdlab.features import normalize
from tdlab.features.dense import KIND_CODE as DENSE_KINDS

#: The names of each role's contract that a part binds (functions, then constants).
CONTRACT = {
    "env": ("env_reset", "env_step", "env_stats_reset", "env_stats_update"),
    "scale": ("scale_obs",),
    "encoder": ("make_input", "encode", "WRITES_X"),
    "learner": ("values", "value", "update", "trace_new", "trace_clear", "trace_visit", "trace_update",
                "trace_dutch"),
    "rule": ("rule_scratch", "episode_start", "rule_values", "learn", "CHOOSES_NEXT_FIRST", "USES_TRACES"),
}

Arrays = Callable[[list], tuple]


def _none(agents) -> tuple:
    return ()


@dataclass(frozen=True)
class Part:
    """One compiled piece of a kernel: which functions of ``module`` fill a role's names."""

    role: str
    name: str
    module: str
    #: Contract name → the module's name for it (names not given are the same in the module).
    renames: dict = field(default_factory=dict)
    #: ``agents → tuple of stacked arrays`` (agent first), the part's ``N``/``F``/``L``.
    arrays: Arrays = _none
    #: How many arrays ``arrays`` returns (fixed per part: the assembled views depend on it).
    n_arrays: int = 0

    def binding(self, contract_name: str) -> str:
        return self.renames.get(contract_name, contract_name)

    def function(self, contract_name: str):
        """The module's object that fills ``contract_name`` (for the python path)."""
        return getattr(import_module(self.module), self.binding(contract_name))

    def views(self, agents: list) -> tuple:
        """The tuple of one agent (``agents`` has one member): the stacked arrays at index 0."""
        return tuple(a[0] for a in self.arrays(agents))


def stack(arrays: list, dtype=np.float64) -> np.ndarray:
    return np.ascontiguousarray(np.stack(arrays), dtype=dtype)


# ----------------------------------------------------------------- environments
def env_part(env_id: str) -> Part:
    """The environment part of a compiled Gymnasium id (its module's ``kernel_*`` functions)."""
    spec = COMPILED_ENVS[env_id]
    renames = {name: "kernel_" + name[len("env_"):] for name in CONTRACT["env"]}
    return Part("env", spec.module.rsplit(".", 1)[1], spec.module, renames)


# ----------------------------------------------------------------- scalings
def _scaling_arrays(agents) -> tuple:
    return stack([a.dense.norm_shift for a in agents]), stack([a.dense.norm_scale for a in agents])


SCALES = {
    normalize.NONE: Part("scale", "raw", "tdlab.features.normalize", {"scale_obs": "raw"}),
    normalize.AFFINE: Part("scale", "affine", "tdlab.features.normalize", {"scale_obs": "affine"},
                           _scaling_arrays, 2),
    normalize.CLIPPED: Part("scale", "clipped", "tdlab.features.normalize", {"scale_obs": "clipped"},
                            _scaling_arrays, 2),
}


# ----------------------------------------------------------------- encoders
def _bins_arrays(agents) -> tuple:
    studies = [a.study for a in agents]
    return (stack([np.asarray(s.features.low, dtype=float) for s in studies]),
            stack([np.asarray(s.features.high, dtype=float) for s in studies]),
            stack([np.asarray(s.features.bins) for s in studies], dtype=np.int64))


def _transposed_matrix(agents) -> np.ndarray:
    """Each agent's family matrix transposed (observation dimensions × features), stacked."""
    return stack([a.dense.W.T for a in agents])


def _random_units_arrays(agents) -> tuple:
    return (_transposed_matrix(agents), stack([a.dense.b for a in agents]),
            np.array([a.activation_code for a in agents], dtype=np.int64),
            np.array([a.dense.unit_scale for a in agents], dtype=np.float64))


def _matrix_arrays(agents) -> tuple:
    return (_transposed_matrix(agents),)


def _rbf_arrays(agents) -> tuple:
    return _transposed_matrix(agents), stack([a.dense.widths for a in agents])


def _tiles_arrays(agents) -> tuple:
    """The coding (fixed) and the index hash table (learned: the agents' own arrays, gathered)."""
    codings = [a.tile_coding for a in agents]
    return (stack([c.tiles for c in codings]), stack([c.widths for c in codings]),
            gather(agents, "iht_keys"), gather(agents, "iht_slots"), gather(agents, "iht_counts"),
            np.array([c.tilings for c in codings], dtype=np.int64))


ENCODERS = {
    "bins": Part("encoder", "bins", "tdlab.features.bins", arrays=_bins_arrays, n_arrays=3),
    "discrete": Part("encoder", "discrete", "tdlab.features.discrete"),
    "random_units": Part("encoder", "random_units", "tdlab.features.random_units", arrays=_random_units_arrays,
                         n_arrays=4),
    "polynomial": Part("encoder", "polynomial", "tdlab.features.polynomial", arrays=_matrix_arrays, n_arrays=1),
    "fourier": Part("encoder", "fourier", "tdlab.features.fourier", arrays=_matrix_arrays, n_arrays=1),
    "rbf": Part("encoder", "rbf", "tdlab.features.rbf", arrays=_rbf_arrays, n_arrays=2),
    "tiles": Part("encoder", "tiles", "tdlab.features.tiles", {"encode": "kernel_encode"}, _tiles_arrays, 6),
}


# ----------------------------------------------------------------- learners
def _visit_arrays(agents) -> tuple:
    from tdlab.exploration import schedules

    powers = [schedules.encode(a.study.learner.alpha, a.study.episodes)[1][0] for a in agents]
    return gather(agents, "visits"), np.array(powers, dtype=np.float64)


def _alpha_scale_arrays(agents) -> tuple:
    return (stack([a.dense.alpha_scale for a in agents]),)


LEARNERS = {
    "tabular": Part("learner", "tabular", "tdlab.learners.tabular"),
    "tabular_visits": Part("learner", "tabular_visits", "tdlab.learners.tabular", {"update": "update_by_visits"},
                           _visit_arrays, 2),
    "linear": Part("learner", "linear", "tdlab.learners.linear"),
    "linear_scaled": Part("learner", "linear_scaled", "tdlab.learners.linear",
                          {"update": "update_scaled", "trace_update": "trace_update_scaled"}, _alpha_scale_arrays, 1),
    "sparse_linear": Part("learner", "sparse_linear", "tdlab.learners.sparse_linear",
                          {"values": "part_values", "value": "part_value", "update": "part_update"}),
}


# ----------------------------------------------------------------- rules
def _double_arrays(agents) -> tuple:
    """Double Q-learning's second estimate Q2 (learned: the agents' own ``w2``, gathered)."""
    return (gather(agents, "w2"),)


def _lambda_arrays(agents) -> tuple:
    """λ per agent (true online SARSA(λ)'s dutch traces have no kind)."""
    return (np.array([a.study.learner.lambda_ for a in agents], dtype=np.float64),)


def _trace_arrays(agents) -> tuple:
    """λ and whether traces replace (1) or accumulate (0), per agent."""
    learners = [a.study.learner for a in agents]
    return (np.array([lr.lambda_ for lr in learners], dtype=np.float64),
            np.array([lr.traces == "replacing" for lr in learners], dtype=np.int64))


RULES = {
    "q_learning": Part("rule", "q_learning", "tdlab.learners.q_learning"),
    "sarsa": Part("rule", "sarsa", "tdlab.learners.sarsa"),
    "expected_sarsa": Part("rule", "expected_sarsa", "tdlab.learners.expected_sarsa"),
    "double_q": Part("rule", "double_q", "tdlab.learners.double_q", arrays=_double_arrays, n_arrays=1),
    "sarsa_lambda": Part("rule", "sarsa_lambda", "tdlab.learners.sarsa_lambda", arrays=_trace_arrays, n_arrays=2),
    "watkins_q": Part("rule", "watkins_q", "tdlab.learners.watkins_q", arrays=_trace_arrays, n_arrays=2),
    "true_online_sarsa": Part("rule", "true_online_sarsa", "tdlab.learners.true_online_sarsa", arrays=_lambda_arrays,
                              n_arrays=1),
}

#: ``learner.rule`` with ``learner.lambda``: the rule's form with eligibility traces.
WITH_TRACES = {"sarsa": "sarsa_lambda", "q_learning": "watkins_q"}


def rule_part(learner) -> Part:
    """The rule part of a study's ``learner`` (``sarsa`` + λ is SARSA(λ), ``q_learning`` + λ Watkins's Q(λ))."""
    if learner.lambda_ is not None and learner.rule in WITH_TRACES:
        return RULES[WITH_TRACES[learner.rule]]
    return RULES[learner.rule]


# ----------------------------------------------------------------- choice
@dataclass(frozen=True)
class PartSet:
    """The five parts of one kernel, in the loop's order of roles."""

    env: Part
    scale: Part
    encoder: Part
    learner: Part
    rule: Part

    @property
    def roles(self) -> tuple[Part, ...]:
        return self.env, self.scale, self.encoder, self.learner, self.rule

    @property
    def key(self) -> str:
        """A readable name of the combination (it names the assembled module)."""
        return "-".join(p.name for p in self.roles)


def parts_of(agent, env_id: str | None = None) -> PartSet:
    """The parts an agent's kernel is made of (``env_id``: a compiled id; None for the python path's env)."""
    study = agent.study
    features = study.features
    dense = features.kind in DENSE_KINDS
    if features.kind == "tiles":
        env = env_part(env_id) if env_id is not None else None
        return PartSet(env, SCALES[normalize.NONE], ENCODERS["tiles"], LEARNERS["sparse_linear"],
                       rule_part(study.learner))
    if dense:
        # A dense map's raw observation is the affine map with m = 0, h = 1 ((s − 0) / 1 is s to the bit), so
        # scaled and unscaled dense studies share one kernel: one compile fewer, and the cost of the map (a
        # subtraction and a division per observation dimension) is not measurable beside the features.
        kind = agent.dense.norm_kind
        scale = SCALES[normalize.AFFINE if kind == normalize.NONE else kind]
        learner = LEARNERS["linear_scaled" if agent.dense.alpha_scale is not None else "linear"]
    else:
        scale = SCALES[normalize.NONE]
        learner = LEARNERS["tabular_visits" if getattr(study.learner.alpha, "kind", None) == "visits" else "tabular"]
    encoder = ENCODERS[features.kind if dense or features.kind == "bins" else "discrete"]
    env = env_part(env_id) if env_id is not None else None
    return PartSet(env, scale, encoder, learner, rule_part(study.learner))


def gather(agents, name: str) -> np.ndarray:
    """The agents' arrays ``name`` as one array (agent first), each agent's array a view of its row.

    When the arrays already are consecutive rows of one block (as
    :func:`tdlab.engine.build_agents` makes them), that part of the block is
    returned and nothing is copied.  Otherwise (a shard's or a resumed group's
    agents picked out of a population) they are stacked into a new array, and
    each agent's array is replaced by its row.  Either way a population's
    tables or weights exist once, in the array the kernel updates.
    """
    rows = _consecutive_rows(agents, name)
    if rows is not None:
        return rows
    first = getattr(agents[0], name)
    stacked = np.empty((len(agents),) + first.shape, dtype=first.dtype)
    for k, agent in enumerate(agents):
        stacked[k] = getattr(agent, name)
        setattr(agent, name, stacked[k])
    return stacked


def _consecutive_rows(agents, name: str) -> np.ndarray | None:
    """The rows of one C-contiguous block that the agents' arrays ``name`` are, in order; else None."""
    arrays = [getattr(a, name) for a in agents]
    base = arrays[0].base
    if (base is None or not isinstance(base, np.ndarray) or base.ndim != arrays[0].ndim + 1
            or not base.flags.c_contiguous or base.shape[1:] != arrays[0].shape):
        return None
    start = base.__array_interface__["data"][0]
    stride = base.strides[0]
    first = (arrays[0].__array_interface__["data"][0] - start) // stride
    for k, array in enumerate(arrays):
        if array.base is not base or array.__array_interface__["data"][0] != start + (first + k) * stride:
            return None
    return base[first:first + len(arrays)]
