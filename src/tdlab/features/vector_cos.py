"""A cosine the compiler can vectorise, for the random-unit features.

``np.cos`` inside numba calls libm one value at a time and dominates a linear
Q-learning step with 400 cos units (~2.6 µs of ~5 µs).  This version is
branch-free, so LLVM vectorises the loop over units (~0.75 µs for 400 units):
Cody–Waite reduction by π/2 with a three-part constant, then fdlibm's
minimax polynomials for sin and cos on [−π/4, π/4].  Its absolute error is at
most ~2.2e-16 (checked against ``np.cos`` in the tests) for |x| < 1e5, far
beyond any argument ``W·s + b`` of a random unit.

The environment kernels keep ``np.cos``: they must reproduce Gymnasium's
dynamics bit for bit.
"""

from __future__ import annotations

import numpy as np
from numba import njit

# π/2 split into three parts (fdlibm's pio2_1, pio2_2, pio2_3): k·PIO2_1 is exact for |k| < 2^20.
PIO2_1 = 1.57079632673412561417e00
PIO2_2 = 6.07710050650619224932e-11
PIO2_3 = 2.02226624879595063154e-21
TWO_OVER_PI = 6.36619772367581382433e-01

# fdlibm __kernel_sin / __kernel_cos minimax coefficients on [−π/4, π/4].
S1, S2, S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
S4, S5, S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
C1, C2, C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
C4, C5, C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11


@njit(cache=True)
def vector_cos(x):
    """cos(x) with absolute error ≲ 2.2e-16 for |x| < 1e5, written to vectorise."""
    k = np.rint(x * TWO_OVER_PI)
    r = ((x - k * PIO2_1) - k * PIO2_2) - k * PIO2_3
    z = r * r
    sin_r = r + r * z * (S1 + z * (S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)))))
    cos_r = 1.0 - 0.5 * z + z * z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6)))))
    # k mod 4 in floating point (k is a whole number: k/4, its floor, 4·floor and the difference are
    # exact), the quadrant ``np.int64(k) & 3`` was: AVX2 has no packed float64 → int64 conversion, so
    # that one conversion ran element by element in the vectorised loop.
    quadrant = k - 4.0 * np.floor(k * 0.25)
    value = cos_r if (quadrant == 0.0 or quadrant == 2.0) else sin_r
    return -value if (quadrant == 1.0 or quadrant == 2.0) else value
