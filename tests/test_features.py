"""Random-unit features follow the study's definition."""

import numpy as np
import pytest

from tdlab.features.random_units import ACTIVATION_CODE, compute, draw_units
from tdlab.features.vector_cos import vector_cos
from tdlab.features import bins


def test_unit_weights_and_offsets_have_the_stated_distributions():
    rng = np.random.default_rng(0)
    W, b = draw_units(rng, [5.0, 2.0, 1.0, 0.5], 2000, 4)
    assert W.shape == (8000, 4) and b.shape == (8000,)
    for k, scale in enumerate([5.0, 2.0, 1.0, 0.5]):
        group = W[k * 2000:(k + 1) * 2000]
        assert group.std() == pytest.approx(np.sqrt(2 * scale), rel=0.03)
        assert abs(group.mean()) < 0.05 * np.sqrt(2 * scale)
    assert b.min() >= 0 and b.max() < 2 * np.pi and b.mean() == pytest.approx(np.pi, rel=0.03)


@pytest.mark.parametrize("activation, f", [
    ("cos", np.cos), ("sigmoid", lambda z: 1 / (1 + np.exp(-z))), ("tanh", np.tanh)])
def test_features_are_f_of_w_s_plus_b(activation, f):
    rng = np.random.default_rng(1)
    W, b = draw_units(rng, [5.0, 2.0, 1.0, 0.5], 100, 4)
    WT = np.ascontiguousarray(W.T)
    for _ in range(50):
        s = rng.normal(size=4)
        x = np.zeros(400)
        compute(s, WT, b, ACTIVATION_CODE[activation], x)
        assert np.allclose(x, f(W @ s + b), rtol=0, atol=1e-13)


def test_vector_cos_is_as_accurate_as_libm():
    z = np.random.default_rng(2).uniform(-300, 300, 200000)
    mine = np.array([vector_cos(v) for v in z[:20000]])
    assert np.abs(mine - np.cos(z[:20000])).max() <= 4.5e-16


def test_bins_clip_at_the_bounds_and_flatten_row_major():
    low, high, count = np.array([-1.0, 0.0]), np.array([1.0, 10.0]), np.array([4, 5])
    assert bins.bin_index(np.array([-5.0, -5.0]), low, high, count) == 0
    assert bins.bin_index(np.array([5.0, 50.0]), low, high, count) == 19
    assert bins.bin_index(np.array([-0.4, 4.1]), low, high, count) == 1 * 5 + 2
    assert bins.bin_index(np.array([1.0, 10.0]), low, high, count) == 3 * 5 + 4
