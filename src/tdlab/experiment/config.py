"""The study schema: what a study YAML file may say, validated with pydantic.

A study has these top-level keys (they are the user interface; keep the names):

| key            | meaning                                                          |
|----------------|------------------------------------------------------------------|
| name           | the study's name                                                 |
| description    | one line shown by ``tdlab presets``                              |
| env            | ``id`` (a Gymnasium id), ``max_episode_steps``, env keyword args  |
| features       | ``kind`` (random_units, polynomial, fourier, rbf, tiles, bins, discrete) and its settings |
| learner        | ``kind`` (linear, tabular), ``rule``, ``alpha``, ``gamma``, ``q_init`` |
| exploration    | ``epsilon``: a number or a schedule                               |
| episodes       | training episodes per agent                                      |
| seeds          | agents (seeds) per configuration                                 |
| seed           | the root seed every agent's random stream derives from           |
| test_episodes  | greedy (ε = 0) episodes after training, without learning         |
| evaluation     | ``every``, ``episodes``: greedy episodes during training         |
| grid           | dotted key → list of values; the cross product are configurations |
| cases          | a list of configurations (dotted key → value, optional ``label``), crossed with ``grid`` |
| snapshots      | moments (episode indices, ``half``, ``end``) to store every agent's Q-table |
| plots          | optional hints for the figures (facets, heatmap axes, window)    |
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from tdlab.runtime import ACTIVATIONS  # the device runtime's list: one source, and no numba import here


class Strict(BaseModel):
    """A model that refuses unknown keys and never coerces across types silently.

    ``strict``: a number is a number: ``true`` or ``'100'`` where an int or a float
    is expected is refused (pydantic's lax mode would read them as 1 and 100), and
    an int field takes only an int (a float field takes an int too).
    """

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)


Probability = Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)]


class ConstantSchedule(Strict):
    """ε_k = value."""

    kind: Literal["constant"]
    value: Probability


class ExponentialSchedule(Strict):
    """ε_k = max(min, init · factor^k)."""

    kind: Literal["exponential"]
    init: Probability
    factor: Annotated[float, Field(gt=0.0, le=1.0)]
    min: Probability = 0.0


class GlieSchedule(Strict):
    """ε_k = b / (b + k): greedy in the limit with infinite exploration."""

    kind: Literal["glie"]
    b: Annotated[float, Field(gt=0.0, allow_inf_nan=False)]


class DecreasingSchedule(Strict):
    """ε_k = value · (1 − 1/N)^k: multiplied by (1 − 1/N) after each of the N training episodes."""

    kind: Literal["decreasing"]
    value: Probability
    n: Annotated[int, Field(ge=2)] | None = None  # default: the number of training episodes


class DecreasingStepSize(Strict):
    """α_k = value · (1 − 1/N)^k, the thesis' "decreasing parameter" option for the step size."""

    kind: Literal["decreasing"]
    value: Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
    n: Annotated[int, Field(ge=2)] | None = None


class VisitCountStepSize(Strict):
    """α = 1 / N(s, a)^ω, N(s, a) the updates of that pair so far (tabular learners; ω in (0.5, 1] converges)."""

    kind: Literal["visits"]
    power: Annotated[float, Field(gt=0.0, le=1.0)] = 1.0


Schedule = Annotated[Union[ConstantSchedule, ExponentialSchedule, GlieSchedule, DecreasingSchedule],
                     Field(discriminator="kind")]


class Exploration(Strict):
    """ε-greedy behaviour during training (the test phase is always greedy)."""

    epsilon: Union[Probability, Schedule] = 0.1

    @field_validator("epsilon", mode="after")
    @classmethod
    def _as_schedule(cls, value):
        if isinstance(value, (int, float)):
            return ConstantSchedule(kind="constant", value=float(value))
        return value


MODULE_NAME = r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$"


class EnvSpec(BaseModel):
    """A Gymnasium environment id, its step cap, and its keyword arguments.

    ``import`` names modules to import before the id is looked up (they
    register the user's own environments with Gymnasium).  Importing runs the
    module's code, which is why it must be written in the study file.
    """

    model_config = ConfigDict(extra="allow", frozen=True, strict=True)

    id: str
    max_episode_steps: Annotated[int, Field(ge=1)] | None = None
    modules: list[Annotated[str, Field(pattern=MODULE_NAME, max_length=200)]] = Field(default=[], alias="import")

    @field_validator("modules", mode="before")
    @classmethod
    def _one_or_many(cls, value):
        return [value] if isinstance(value, str) else value

    @property
    def kwargs(self) -> dict[str, Any]:
        """The keyword arguments for the environment (everything but id and the cap)."""
        return dict(self.model_extra or {})


class Normalization(Strict):
    """How an observation is scaled before a dense feature map (``features.normalize``).

    * ``none``: the raw observation (the random units' default: Study 1 as it was);
    * ``bounds``: ``s̃_j = (s_j − m_j) / h_j`` with ``m_j``, ``h_j`` the centre and half-width of
      ``[low_j, high_j]``, clipped to [−1, 1]; the bounds are the observation space's unless
      ``low``/``high`` are given (the default of ``polynomial``, ``fourier`` and ``rbf``);
    * ``standardize``: ``s̃_j = (s_j − μ_j) / σ_j`` with the mean and standard deviation of
      ``samples`` draws of the observation space (uniform over ``[low, high]``), made from the
      agent's own initialisation stream: scikit-learn's ``StandardScaler`` fitted on
      ``observation_space.sample()``.
    """

    kind: Literal["none", "bounds", "standardize"]
    low: list[Annotated[float, Field(allow_inf_nan=False)]] | None = None
    high: list[Annotated[float, Field(allow_inf_nan=False)]] | None = None
    samples: Annotated[int, Field(ge=2)] = 10_000

    @model_validator(mode="before")
    @classmethod
    def _from_name(cls, data):
        return {"kind": data} if isinstance(data, str) else data

    @model_validator(mode="after")
    def _consistent(self):
        if (self.low is None) != (self.high is None):
            raise ValueError("low and high: give both (one entry per observation dimension) or neither")
        if self.low is not None:
            if self.kind == "none":
                raise ValueError("low and high: kind none does not scale the observation; use bounds or standardize")
            if len(self.low) != len(self.high):
                raise ValueError(f"low and high need the same length (got {len(self.low)} and {len(self.high)})")
            for j, (lo, hi) in enumerate(zip(self.low, self.high)):
                if not lo < hi:
                    raise ValueError(f"dimension {j}: need low < high (got low={lo}, high={hi})")
        if "samples" in self.model_fields_set and self.kind != "standardize":
            raise ValueError(f"samples: only kind standardize draws samples (got kind {self.kind})")
        return self


NO_NORMALIZATION = Normalization(kind="none")
BOUNDS_NORMALIZATION = Normalization(kind="bounds")


class RandomUnitsFeatures(Strict):
    """Groups of random units ``f(W_k s + b_k)``, ``W_k ~ sqrt(2 scale_k) N(0,1)``.

    ``rbf_sampler_scale: true`` multiplies every unit by ``sqrt(2 / units_per_scale)``: with cos
    units each group is then exactly scikit-learn's ``RBFSampler(gamma=scale_k, n_components=U)``.
    """

    kind: Literal["random_units"]
    scales: list[Annotated[float, Field(gt=0.0, allow_inf_nan=False)]] = [5.0, 2.0, 1.0, 0.5]
    units_per_scale: Annotated[int, Field(ge=1)] = 100
    activation: Literal[ACTIVATIONS] = "cos"  # type: ignore[valid-type]
    rbf_sampler_scale: bool = False
    normalize: Normalization = NO_NORMALIZATION

    @property
    def n_features(self) -> int:
        return len(self.scales) * self.units_per_scale


class PolynomialFeatures(Strict):
    """S&B §9.5.1: ``x_i(s) = Π_j s̃_j^{c_ij}`` for every ``c_i ∈ {0, …, n}^k``: ``(n+1)^k`` features."""

    kind: Literal["polynomial"]
    order: Annotated[int, Field(ge=1, le=10)] = 2
    normalize: Normalization = BOUNDS_NORMALIZATION


def _require_bounds(normalize, why: str) -> None:
    """A feature family defined on a bounded box refuses any other observation scaling."""
    if normalize.kind != "bounds":
        raise ValueError(f"normalize: {why} needs normalize: bounds (got {normalize.kind})")


class FourierFeatures(Strict):
    """S&B §9.5.2 (Konidaris, Osentoski & Thomas 2011): ``x_i(s) = cos(π c_iᵀ u)``, ``u = (s̃ + 1) / 2 ∈ [0, 1]^k``.

    ``coupling: full`` takes every ``c_i ∈ {0, …, n}^k`` (``(n+1)^k`` features);
    ``independent`` only those with at most one non-zero entry (``1 + k·n``).
    ``step_sizes: inverse_norm`` gives feature i the step size ``α_i = α / ‖c_i‖`` (``α_0 = α``).
    """

    kind: Literal["fourier"]
    order: Annotated[int, Field(ge=1, le=20)] = 3
    coupling: Literal["full", "independent"] = "full"
    step_sizes: Literal["equal", "inverse_norm"] = "equal"
    normalize: Normalization = BOUNDS_NORMALIZATION

    @model_validator(mode="after")
    def _bounded(self):
        _require_bounds(self.normalize, "the Fourier basis is defined on [0, 1]^k, so it")
        return self


class RBFFeatures(Strict):
    """S&B §9.5.5: ``x_i(s) = exp(−Σ_j (s̃_j − c_ij)² / (2 σ_j²))``, centres ``c_i`` on a grid over [−1, 1]^k.

    ``centres`` gives the number of centres per dimension (one number: the same for every
    dimension); ``width`` the σ_j in normalised units (default: the grid's spacing ``2 / (n_j − 1)``).
    """

    kind: Literal["rbf"]
    centres: Union[Annotated[int, Field(ge=1, le=1000)], list[Annotated[int, Field(ge=1, le=1000)]]] = 10
    width: Union[Annotated[float, Field(gt=0.0, allow_inf_nan=False)],
                 list[Annotated[float, Field(gt=0.0, allow_inf_nan=False)]], None] = None
    normalize: Normalization = BOUNDS_NORMALIZATION

    @model_validator(mode="after")
    def _bounded(self):
        _require_bounds(self.normalize, "the centres lie on a grid over [−1, 1]^k, so rbf")
        if isinstance(self.centres, list) and isinstance(self.width, list) and len(self.centres) != len(self.width):
            raise ValueError(f"width: needs one entry per entry of centres ({len(self.centres)}), got {len(self.width)}")
        return self


#: The feature maps of the linear learner: dense vectors x(s).
DENSE_FEATURE_KINDS = ("random_units", "polynomial", "fourier", "rbf")

#: Largest ``features.iht_size`` (weights per action); a typo must not exhaust memory.
MAX_IHT_SIZE = 10_000_000


class TilesFeatures(Strict):
    """S&B §9.5.4: tile coding exactly as Sutton's ``tiles3`` (see :mod:`tdlab.features.tiles`).

    The observation is passed to ``tiles(iht, tilings, floats)`` as
    ``f_j = tiles_j · s_j / (high_j − low_j)`` (``tiles_j`` tiles across the range,
    not shifted by ``low_j``, as the book's Mountain Car code passes it); ``low``/``high``
    default to the observation space's bounds.  ``iht_size`` is the size of the index hash
    table, i.e. the weights per action.  The action is not hashed into the tiles: each
    action has its own weights.
    """

    kind: Literal["tiles"]
    tilings: Annotated[int, Field(ge=1, le=4096)] = 8
    tiles: Union[Annotated[int, Field(ge=1, le=1_000_000)], list[Annotated[int, Field(ge=1, le=1_000_000)]]] = 8
    iht_size: Annotated[int, Field(ge=1, le=MAX_IHT_SIZE)] = 4096
    low: list[Annotated[float, Field(allow_inf_nan=False)]] | None = None
    high: list[Annotated[float, Field(allow_inf_nan=False)]] | None = None

    @model_validator(mode="after")
    def _consistent(self):
        if self.iht_size < self.tilings:
            raise ValueError(f"iht_size: the index hash table needs room for at least one tile per tiling "
                             f"(tilings = {self.tilings}, got iht_size = {self.iht_size})")
        if (self.low is None) != (self.high is None):
            raise ValueError("low and high: give both (one entry per observation dimension) or neither "
                             "(the observation space's bounds)")
        if self.low is not None:
            if len(self.low) != len(self.high):
                raise ValueError(f"low and high need the same length (got {len(self.low)} and {len(self.high)})")
            for j, (lo, hi) in enumerate(zip(self.low, self.high)):
                if not lo < hi:
                    raise ValueError(f"dimension {j}: need low < high (got low={lo}, high={hi})")
            if isinstance(self.tiles, list) and len(self.tiles) != len(self.low):
                raise ValueError(f"tiles: needs one entry per entry of low and high ({len(self.low)}), "
                                 f"got {len(self.tiles)}")
        return self


class BinsFeatures(Strict):
    """An equal-width grid over the observation; values outside the bounds are clipped.

    ``preset: thesis`` fills ``bins``/``low``/``high`` with the thesis' robot
    discretisation for the environment's rays (see ``features.bins.thesis_grid``).
    """

    kind: Literal["bins"]
    preset: Literal["thesis"] | None = None
    bins: list[Annotated[int, Field(ge=1)]]
    low: list[float]
    high: list[float]

    @model_validator(mode="after")
    def _consistent(self):
        if not (len(self.bins) == len(self.low) == len(self.high)):
            raise ValueError(
                f"bins, low and high need one entry per observation dimension "
                f"(got {len(self.bins)}, {len(self.low)}, {len(self.high)})"
            )
        for j, (lo, hi) in enumerate(zip(self.low, self.high)):
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ValueError(f"dimension {j}: need finite low < high (got low={lo}, high={hi})")
        return self

    @property
    def n_states(self) -> int:
        return math.prod(self.bins)


class DiscreteFeatures(Strict):
    """A Discrete observation used directly as the table index."""

    kind: Literal["discrete"]


DenseFeatures = (RandomUnitsFeatures, PolynomialFeatures, FourierFeatures, RBFFeatures)

#: The features of the linear learner: the dense families and tile coding (binary, given by its active tiles).
LINEAR_FEATURE_KINDS = DENSE_FEATURE_KINDS + ("tiles",)

Features = Annotated[Union[RandomUnitsFeatures, PolynomialFeatures, FourierFeatures, RBFFeatures, TilesFeatures,
                           BinsFeatures, DiscreteFeatures], Field(discriminator="kind")]


class UniformInit(Strict):
    """Q₀(s, a) ~ Uniform(low, high), drawn per agent from its own initialisation stream."""

    kind: Literal["uniform"]
    low: Annotated[float, Field(allow_inf_nan=False)]
    high: Annotated[float, Field(allow_inf_nan=False)]

    @model_validator(mode="after")
    def _ordered(self):
        if not self.low < self.high:
            raise ValueError(f"needs low < high (got low={self.low}, high={self.high})")
        return self


class Learner(Strict):
    """The value function and its TD rule.

    ``lambda`` (a Python keyword: the field is ``lambda_``) adds eligibility
    traces: ``rule: sarsa`` becomes SARSA(λ) (S&B §12.7), ``rule: q_learning``
    Watkins's Q(λ) (§12.10); ``traces`` says whether they accumulate (the
    default) or replace.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True, strict=True)

    kind: Literal["linear", "tabular"]
    rule: Literal["q_learning", "sarsa", "expected_sarsa", "double_q", "true_online_sarsa"] = "q_learning"
    lambda_: Probability | None = Field(default=None, alias="lambda")
    traces: Literal["accumulating", "replacing"] | None = None
    alpha: Union[Annotated[float, Field(gt=0.0, allow_inf_nan=False)],
                 Annotated[Union[DecreasingStepSize, VisitCountStepSize], Field(discriminator="kind")]]
    gamma: Probability
    q_init: Union[Annotated[float, Field(allow_inf_nan=False)], UniformInit] = 0.0
    #: How a time-limit truncation ends the TD target: ``bootstrap`` (it is not the end of the MDP,
    #: the right default) or ``terminal`` (as code written for old Gym's single ``done`` flag did).
    truncation: Literal["bootstrap", "terminal"] = "bootstrap"

    @model_validator(mode="after")
    def _traces_with_their_rules(self):
        if self.lambda_ is not None and self.rule not in ("sarsa", "q_learning", "true_online_sarsa"):
            raise ValueError(f"learner.lambda: eligibility traces are defined for rule sarsa (SARSA(λ)), "
                             f"q_learning (Watkins's Q(λ)) and true_online_sarsa, not {self.rule}")
        if self.rule == "true_online_sarsa":
            if self.lambda_ is None:
                raise ValueError("learner.lambda: rule true_online_sarsa needs λ in [0, 1]")
            if self.traces is not None:
                raise ValueError("learner.traces: true online SARSA(λ) has its own (dutch) traces; leave traces out")
            if self.kind != "linear":
                raise ValueError("learner.rule: true_online_sarsa is for linear learners (learner.kind: linear)")
        if self.traces is not None and self.lambda_ is None:
            raise ValueError(f"learner.traces: {self.traces} traces need learner.lambda (λ in [0, 1])")
        return self


class LearningCurvesHints(Strict):
    """Which varied keys make the rows, columns and lines of the learning-curve figure."""

    rows: str | None = None
    cols: str | None = None
    hue: str | None = None
    #: the y axis' range of every panel (a book's axis); early episodes far below it are cut off, and said so
    y_range: Annotated[list[Annotated[float, Field(allow_inf_nan=False)]], Field(min_length=2, max_length=2)] | None = None

    @model_validator(mode="after")
    def _ordered(self):
        if self.y_range is not None and not self.y_range[0] < self.y_range[1]:
            raise ValueError(f"plots.learning_curves.y_range: needs [low, high] with low < high (got {self.y_range})")
        return self


class ValueHeatmapHints(Strict):
    """The two observation dimensions of the value heatmaps (the others are averaged)."""

    x: Annotated[int, Field(ge=0)] = 0
    y: Annotated[int, Field(ge=0)] | None = None  # default: 1 for 2-D observations, else 2


class SweepHints(Strict):
    """The sweep figure (S&B Figure 6.3's picture): mean return over a range of episodes against a varied key.

    ``x`` is the varied key on the horizontal axis, ``hue`` the varied key whose
    values are the lines; ``first: N`` summarises each seed's first N training
    episodes, ``last: N`` its last N (at least one of them).
    """

    x: str
    hue: str | None = None
    first: Annotated[int, Field(ge=1)] | None = None
    last: Annotated[int, Field(ge=1)] | None = None
    #: the y axis' range (as the book's figure); points outside it are listed in the caption
    y_range: Annotated[list[Annotated[float, Field(allow_inf_nan=False)]], Field(min_length=2, max_length=2)] | None = None

    @model_validator(mode="after")
    def _a_range(self):
        if self.y_range is not None and not self.y_range[0] < self.y_range[1]:
            raise ValueError(f"plots.sweep.y_range: needs [low, high] with low < high (got {self.y_range})")
        if self.first is None and self.last is None:
            raise ValueError("plots.sweep: needs first, last or both (the episodes each point averages)")
        if self.hue is not None and self.hue == self.x:
            raise ValueError(f"plots.sweep: x and hue must be two different keys (both {self.x!r})")
        return self


class StepsPerEpisodeHints(Strict):
    """The steps-per-episode figure: ``episodes: N`` draws the first N training episodes only."""

    episodes: Annotated[int, Field(ge=1)] | None = None


class PlotHints(Strict):
    """Optional hints for the figures; unknown keys are refused like everywhere else."""

    learning_curves: LearningCurvesHints = LearningCurvesHints()
    value_heatmap: ValueHeatmapHints = ValueHeatmapHints()
    window: Annotated[int, Field(ge=1)] = 100  # episodes per window of the windowed-return figure
    sweep: SweepHints | None = None  # the sweep figure, drawn only when given
    steps_per_episode: StepsPerEpisodeHints = StepsPerEpisodeHints()


class Evaluation(Strict):
    """Greedy episodes during training, as Stable-Baselines3's ``EvalCallback`` runs them.

    After every ``every`` training episodes the agent runs ``episodes`` greedy
    episodes (ε = 0, ties to the lowest index, no learning).  They draw their
    start states from a stream of their own, so training is identical with or
    without evaluation.
    """

    every: Annotated[int, Field(ge=1)]
    episodes: Annotated[int, Field(ge=1)] = 10


class Record(Strict):
    """Which episodes the run folder keeps as rows of ``episodes.parquet``.

    ``every: k`` keeps every k-th training episode — training episodes
    ``k−1, 2k−1, 3k−1, …`` (0-based: the k-th, the 2k-th, …), so the last one is
    kept when k divides ``episodes`` — and every evaluation and test episode.
    The summary (final return, test return, success rates, first arrival) is
    computed from every episode as it finishes, so it does not depend on ``k``.
    """

    every: Annotated[int, Field(ge=1)] = 1


class Study(Strict):
    """One configuration of a study after its grid and cases are expanded (or the study itself)."""

    name: str
    description: str = ""
    env: EnvSpec
    features: Features
    learner: Learner
    exploration: Exploration = Exploration()
    episodes: Annotated[int, Field(ge=1)]
    seeds: Annotated[int, Field(ge=1)] = 10
    seed: Annotated[int, Field(ge=0)] = 0
    test_episodes: Annotated[int, Field(ge=0)] = 0
    evaluation: Evaluation | None = None
    grid: dict[str, list[Any]] = {}
    cases: list[dict[str, Any]] = []
    snapshots: Annotated[list[Union[Annotated[int, Field(ge=0)], Literal["half", "end"]]],
                         Field(max_length=10_000)] = []  # each moment stores every agent's table
    plots: PlotHints = PlotHints()
    record: Record = Record()

    @property
    def evaluation_schedule(self) -> tuple[int, int]:
        """``(every, episodes)`` of the evaluation during training; ``(0, 0)`` without it."""
        return (self.evaluation.every, self.evaluation.episodes) if self.evaluation else (0, 0)

    @property
    def engine_episodes(self) -> int:
        """Every episode an agent runs: training, evaluation rounds (``episodes`` after every ``every``), test."""
        every, n_eval = self.evaluation_schedule
        return self.episodes + (n_eval * (self.episodes // every) if every else 0) + self.test_episodes

    def env_kwargs(self) -> dict[str, Any]:
        """The environment's keyword arguments, with the discount of potential-based shaping filled in.

        ``reward: potential`` adds ``F = γ Φ(s') − Φ(s)``; it leaves the optimal
        policy unchanged only for the learner's own γ, so tdlab passes it.
        """
        kwargs = dict(self.env.kwargs)
        if kwargs.get("reward") == "potential":
            kwargs.setdefault("potential_gamma", self.learner.gamma)
        return kwargs

    @model_validator(mode="after")
    def _shaping_uses_the_learners_gamma(self):
        given = self.env.kwargs.get("potential_gamma")
        if given is not None and given != self.learner.gamma:
            raise ValueError(f"env.potential_gamma: potential-based shaping keeps the optimal policy only with the "
                             f"learner's discount (learner.gamma = {self.learner.gamma}, got {given}); leave it out "
                             "and tdlab fills it in")
        return self

    def snapshot_moments(self) -> list[tuple[str, int]]:
        """``(label, episode)`` of each snapshot: the learned state before that training episode.

        ``half`` is episode ``episodes // 2`` and ``end`` is ``episodes`` (after the last one).
        """
        moments = []
        for moment in self.snapshots:
            episode = {"half": self.episodes // 2, "end": self.episodes}.get(moment, moment)  # type: ignore[arg-type]
            if (str(moment), episode) not in moments:
                moments.append((str(moment), int(episode)))
        return moments

    @model_validator(mode="after")
    def _evaluation_within_training(self):
        if self.evaluation is not None and self.evaluation.every > self.episodes:
            raise ValueError(f"evaluation.every: {self.evaluation.every} is more than the {self.episodes} training "
                             "episodes, so no evaluation would run")
        return self

    @model_validator(mode="after")
    def _snapshots_in_range(self):
        for moment in self.snapshots:
            if isinstance(moment, int) and moment > self.episodes:
                raise ValueError(f"snapshots: episode {moment} is past the last training episode ({self.episodes})")
        return self

    @model_validator(mode="before")
    @classmethod
    def _discrete_features_by_default(cls, data):
        """A tabular learner without a ``features`` key reads a Discrete observation as its table index."""
        if isinstance(data, dict) and "features" not in data and isinstance(data.get("learner"), dict) \
                and data["learner"].get("kind") == "tabular":
            data = {**data, "features": {"kind": "discrete"}}
        return data

    @model_validator(mode="before")
    @classmethod
    def _expand_feature_preset(cls, data):
        """``features: {kind: bins, preset: thesis}`` → the thesis grid for the env's rays."""
        if not isinstance(data, dict):
            return data
        features, env = data.get("features"), data.get("env")
        if isinstance(features, dict) and features.get("kind") == "bins" and features.get("preset") == "thesis":
            from tdlab.envs.shapes import THESIS_RAYS
            from tdlab.features.bins import thesis_grid

            env = env if isinstance(env, dict) else {}
            rays = env.get("rays", THESIS_RAYS)
            ray_range = env.get("ray_range", 300.0)
            if isinstance(ray_range, bool) or not isinstance(ray_range, (int, float)) or not (
                    math.isfinite(ray_range) and ray_range > 0):
                raise ValueError(f"env.ray_range: needs a finite number > 0 (got {ray_range!r})")
            grid = thesis_grid(len(rays) if isinstance(rays, (list, tuple)) else 0, ray_range)
            data = {**data, "features": {**grid, **features}}
        return data

    @model_validator(mode="after")
    def _learner_matches_features(self):
        kind = self.features.kind
        dense = ", ".join(LINEAR_FEATURE_KINDS)
        if self.learner.kind == "linear" and kind not in LINEAR_FEATURE_KINDS:
            raise ValueError(f"learner.kind: linear needs features (features.kind {dense}), got {kind!r}")
        if self.learner.kind == "tabular" and kind in LINEAR_FEATURE_KINDS:
            raise ValueError(f"learner.kind: tabular needs a table index (features.kind bins or discrete), got {kind!r}")
        if self.learner.kind == "linear" and isinstance(self.learner.alpha, VisitCountStepSize):
            raise ValueError("learner.alpha: the visit-count step size counts table entries N(s, a), so it needs "
                             "learner.kind: tabular")
        visits = isinstance(self.learner.alpha, VisitCountStepSize)
        if visits and (self.learner.lambda_ is not None or self.learner.rule == "double_q"):
            what = "learner.lambda" if self.learner.lambda_ is not None else "learner.rule: double_q"
            raise ValueError(f"learner.alpha: the visit-count step size (one N(s, a) per table entry) is not defined "
                             f"with {what}; give α as a number or a decreasing schedule")
        if (self.learner.rule == "true_online_sarsa" and kind == "fourier"
                and getattr(self.features, "step_sizes", "equal") != "equal"):
            raise ValueError("features.step_sizes: true online SARSA(λ) is defined with one α for every feature "
                             "(its dutch trace holds α); use equal")
        if self.learner.traces == "replacing" and kind in LINEAR_FEATURE_KINDS and kind != "tiles":
            raise ValueError(f"learner.traces: replacing traces (z_i ← 1, S&B §12.7) are defined for binary features "
                             f"(bins, discrete, tiles), not {kind} features; use accumulating")
        if self.learner.kind == "linear" and (not isinstance(self.learner.q_init, float) or self.learner.q_init != 0.0):
            raise ValueError(
                f"learner.q_init: the linear learner starts from w = 0, so q_init must be 0 (got {self.learner.q_init})"
            )
        return self

    @model_validator(mode="after")
    def _heatmap_dimensions_exist(self):
        hints = self.plots.value_heatmap
        if isinstance(self.features, BinsFeatures) and "value_heatmap" in self.plots.model_fields_set:
            n = len(self.features.bins)
            y = hints.y if hints.y is not None else (1 if n == 2 else 2)
            for name, value in (("x", hints.x), ("y", y)):
                if value >= n:
                    raise ValueError(f"plots.value_heatmap.{name}: the observation has dimensions 0 … {n - 1} "
                                     f"(got {value})")
            if hints.x == y:
                raise ValueError(f"plots.value_heatmap: x and y must be two different dimensions (both {y})")
        return self

    @field_validator("grid", mode="after")
    @classmethod
    def _grid_lists_not_empty(cls, grid):
        for key, values in grid.items():
            if not values:
                raise ValueError(f"grid.{key}: needs at least one value")
        return grid
