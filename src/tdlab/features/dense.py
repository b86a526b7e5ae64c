"""An agent's dense feature map x(s): which family, its drawn or fixed parameters, and the scaling before it.

Both engines read the same :class:`DenseMap` (the compiled runner stacks the
arrays of a population; the python path's ``Featurizer`` calls the same
compiled functions on one agent), so a family's features are computed by one
piece of code.  Random draws (the scaling's samples, then the random units)
come from the agent's initialisation stream, in that order.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from tdlab.errors import UserError
from tdlab.features import fourier, normalize, polynomial, rbf, random_units

#: Feature-kind codes of the compiled engine (1 and 2 are the tabular ``bins`` and ``discrete``).
RANDOM_UNITS = 0
POLYNOMIAL = 3
FOURIER = 4
RBF = 5
KIND_CODE = {"random_units": RANDOM_UNITS, "polynomial": POLYNOMIAL, "fourier": FOURIER, "rbf": RBF}

#: More features than this per action is refused (a typo in ``order`` would exhaust memory).
MAX_FEATURES = 100_000

#: ``() → (low, high, dtype)`` of the environment's observation space, asked only when a scaling needs it.
BoundsSource = Callable[[], tuple[np.ndarray, np.ndarray, np.dtype]]


@dataclass
class DenseMap:
    """Everything that turns an observation into the feature vector x(s) of one agent."""

    code: int  # KIND_CODE of the family
    #: The family's matrix, one row per feature: random weights W, exponents, coefficients c_i or centres c_i.
    W: np.ndarray
    b: np.ndarray  # random units' offsets (zeros for the other families)
    norm_kind: int = normalize.NONE
    norm_shift: np.ndarray | None = None  # m_j of s̃_j = (s_j − m_j) / h_j
    norm_scale: np.ndarray | None = None  # h_j
    widths: np.ndarray | None = None  # rbf: σ_j (ones otherwise)
    unit_scale: float = 1.0  # random units: the RBFSampler factor, or 1
    #: α_i / α per feature (Fourier ``step_sizes: inverse_norm``), or None for a common α.
    alpha_scale: np.ndarray | None = None

    def __post_init__(self):
        obs_dim = self.W.shape[1]
        if self.norm_shift is None:
            self.norm_shift = np.zeros(obs_dim)
        if self.norm_scale is None:
            self.norm_scale = np.ones(obs_dim)
        if self.widths is None:
            self.widths = np.ones(obs_dim)

    @property
    def n_features(self) -> int:
        return int(self.W.shape[0])


def _space_bounds(normalization, obs_dim: int, bounds_of: BoundsSource) -> tuple[np.ndarray, np.ndarray, np.dtype]:
    """The bounds a scaling uses: the study's ``low``/``high``, or the observation space's (finite)."""
    if normalization.low is not None:
        if len(normalization.low) != obs_dim:
            raise UserError(f"features.normalize.low: the observations have {obs_dim} dimensions, got "
                            f"{len(normalization.low)} bounds")
        return np.asarray(normalization.low, float), np.asarray(normalization.high, float), np.dtype(np.float64)
    low, high, dtype = bounds_of()
    low, high = np.asarray(low, dtype=np.float64).reshape(-1), np.asarray(high, dtype=np.float64).reshape(-1)
    unbounded = [j for j in range(obs_dim) if not (np.isfinite(low[j]) and np.isfinite(high[j]))]
    if unbounded:
        raise UserError(f"features.normalize: {normalization.kind} needs finite bounds, but the observation space's "
                        f"dimension(s) {', '.join(map(str, unbounded))} are unbounded; give features.normalize.low "
                        "and features.normalize.high (one number per dimension)")
    return low, high, dtype


def _scaling(normalization, obs_dim: int, rng: np.random.Generator, bounds_of: BoundsSource):
    """``(kind code, m, h)`` of the scaling, drawing the standardisation's samples from ``rng``."""
    kind = normalize.KIND_CODE[normalization.kind]
    if kind == normalize.NONE:
        return kind, None, None
    low, high, dtype = _space_bounds(normalization, obs_dim, bounds_of)
    if kind == normalize.CLIPPED:
        return (kind, *normalize.bounds_map(low, high))
    samples = normalize.draw_samples(rng, low, high, normalization.samples, dtype)
    return (kind, *normalize.standardize_map(samples))


def _check_size(n_features: int, key: str) -> None:
    if n_features > MAX_FEATURES:
        raise UserError(f"{key}: gives {n_features} features per action, more than {MAX_FEATURES}; "
                        "choose a lower order or fewer centres")


def _per_dimension(value, obs_dim: int, key: str) -> list:
    if isinstance(value, list):
        if len(value) != obs_dim:
            raise UserError(f"{key}: the observations have {obs_dim} dimensions, got {len(value)} entries")
        return value
    return [value] * obs_dim


def draw_dense_map(study, obs_dim: int, rng: np.random.Generator, bounds_of: BoundsSource) -> DenseMap:
    """The dense feature map of one agent of ``study`` (its scaling first, then its random units)."""
    features = study.features
    norm_kind, shift, scale = _scaling(features.normalize, obs_dim, rng, bounds_of)
    common = dict(norm_kind=norm_kind, norm_shift=shift, norm_scale=scale)
    if features.kind == "random_units":
        W, b = random_units.draw_units(rng, features.scales, features.units_per_scale, obs_dim)
        factor = random_units.rbf_sampler_factor(features.units_per_scale) if features.rbf_sampler_scale else 1.0
        return DenseMap(RANDOM_UNITS, W, b, unit_scale=factor, **common)
    if features.kind == "polynomial":
        _check_size((features.order + 1) ** obs_dim, "features.order")
        C = polynomial.exponents(features.order, obs_dim)
        return DenseMap(POLYNOMIAL, C, np.zeros(C.shape[0]), **common)
    if features.kind == "fourier":
        if features.coupling == "full":
            _check_size((features.order + 1) ** obs_dim, "features.order")
        C = fourier.coefficients(features.order, obs_dim, features.coupling)
        alpha_scale = fourier.step_size_scales(C) if features.step_sizes == "inverse_norm" else None
        return DenseMap(FOURIER, C, np.zeros(C.shape[0]), alpha_scale=alpha_scale, **common)
    assert features.kind == "rbf"
    counts = _per_dimension(features.centres, obs_dim, "features.centres")
    _check_size(int(np.prod(counts)), "features.centres")
    widths = (rbf.default_widths(counts) if features.width is None
              else np.asarray(_per_dimension(features.width, obs_dim, "features.width"), dtype=np.float64))
    centres = rbf.centres(counts)
    return DenseMap(RBF, centres, np.zeros(centres.shape[0]), widths=widths, **common)
