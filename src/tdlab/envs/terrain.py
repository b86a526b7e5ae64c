"""Terrains for the mountain car: the standard sine valley, or hills given as data.

A terrain is described to the kernel by a flat parameter block (see
:data:`TERRAIN_PARAMS`): a kind code, and for ``hills`` up to
:data:`MAX_HILLS` triples ``(position, height, width)``.

- ``mountaincar``: Gymnasium's ``h(x) = 0.45 sin(3x) + 0.55``.
- ``hills``: ``h(x) = Σ_i height_i · cos²(π (x − c_i) / (2 w_i))`` for
  ``|x − c_i| ≤ w_i`` (0 elsewhere): smooth bumps whose height and slope are
  continuous everywhere (the slope is 0 at each hill's edge).  Hills may touch
  but not overlap.

The law of motion is MountainCar's: each step the velocity changes by
``(a − 1)·force − gravity · s(x)`` where ``s(x) = cos(3x)`` for the standard
terrain, i.e. the slope ``h'(x)`` divided by the standard terrain's slope
scale 1.35 (= 3 × 0.45).  For hills ``s(x) = h'(x) / 1.35``, so gravity acts
along the slope exactly as in MountainCar.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

MOUNTAINCAR = 0
HILLS = 1
TERRAIN_KINDS = {"mountaincar": MOUNTAINCAR, "hills": HILLS}
MAX_HILLS = 8
SLOPE_SCALE = 3 * 0.45  # the standard terrain's h'(x) = 1.35 cos(3x)

#: Parameter block: [kind, n_hills, c_0, h_0, w_0, c_1, …].
TERRAIN_PARAMS = 2 + 3 * MAX_HILLS

#: Named hill sets (position, height, width); the goal defaults to the last peak.
NAMED_TERRAINS: dict[str, list[tuple[float, float, float]]] = {
    "two-hills": [(-1.2, 0.8, 0.9), (1.2, 0.6, 0.7), (3.2, 1.0, 0.8)],
    "three-hills": [(-1.2, 0.8, 0.9), (0.9, 0.5, 0.6), (2.2, 0.7, 0.6), (3.6, 1.0, 0.7)],
    "tall-hills": [(-1.2, 1.0, 0.9), (1.0, 0.9, 0.7), (3.3, 1.3, 0.8)],
}
DEFAULT_HILLS = "three-hills"


def parse_terrain(terrain: Any, key: str = "env.terrain") -> tuple[str, list[tuple[float, float, float]]]:
    """``(kind, hills)`` from ``'mountaincar'``, a named hill set, or a list of hills.

    A hill is ``[position, height, width]`` or ``{position, height, width}``.
    Raises :class:`~tdlab.errors.UserError` naming the bad value.
    """
    from tdlab.errors import UserError

    if isinstance(terrain, str):
        if terrain == "mountaincar":
            return "mountaincar", []
        if terrain in NAMED_TERRAINS:
            return "hills", list(NAMED_TERRAINS[terrain])
        names = ", ".join(["mountaincar", *NAMED_TERRAINS])
        raise UserError(f"{key}: unknown terrain {terrain!r} (named terrains: {names}; or a list of hills)")
    if isinstance(terrain, dict) and "hills" in terrain:
        terrain = terrain["hills"]
    if not isinstance(terrain, (list, tuple)) or not terrain:
        raise UserError(f"{key}: needs at least one hill [position, height, width] (got {terrain!r})")
    if len(terrain) > MAX_HILLS:
        raise UserError(f"{key}: at most {MAX_HILLS} hills (got {len(terrain)})")
    hills = []
    for i, hill in enumerate(terrain):
        if isinstance(hill, dict):
            unknown = set(hill) - {"position", "height", "width"}
            if unknown:
                raise UserError(f"{key}.{i}: unknown key {sorted(unknown)[0]!r} (a hill has position, height, width)")
            hill = (hill.get("position"), hill.get("height"), hill.get("width"))
        if not isinstance(hill, (list, tuple)) or len(hill) != 3:
            raise UserError(f"{key}.{i}: a hill is [position, height, width] (got {hill!r})")
        try:
            c, h, w = (float(v) for v in hill)
        except (TypeError, ValueError):
            raise UserError(f"{key}.{i}: position, height and width must be numbers (got {hill!r})") from None
        if not all(math.isfinite(v) for v in (c, h, w)):
            raise UserError(f"{key}.{i}: position, height and width must be finite (got {hill!r})")
        if h <= 0 or w <= 0:
            raise UserError(f"{key}.{i}: height and width must be > 0 (got height={h}, width={w})")
        hills.append((c, h, w))
    hills.sort()
    for (c1, _, w1), (c2, _, w2) in zip(hills, hills[1:]):
        if c2 - c1 < w1 + w2 - 1e-12:
            raise UserError(f"{key}: hills at {c1} (width {w1}) and {c2} (width {w2}) overlap")
    return "hills", hills


def terrain_params(kind: str, hills: list[tuple[float, float, float]]) -> np.ndarray:
    """The flat parameter block of a parsed terrain."""
    block = np.zeros(TERRAIN_PARAMS)
    block[0] = TERRAIN_KINDS[kind]
    block[1] = len(hills)
    for i, (c, h, w) in enumerate(hills):
        block[2 + 3 * i: 5 + 3 * i] = (c, h, w)
    return block


@njit(cache=True)
def height(block, x):
    """Terrain height h(x)."""
    if block[0] == MOUNTAINCAR:
        return np.sin(3 * x) * 0.45 + 0.55
    total = 0.0
    for i in range(int(block[1])):
        c, h, w = block[2 + 3 * i], block[3 + 3 * i], block[4 + 3 * i]
        if abs(x - c) <= w:
            total += h * np.cos(np.pi * (x - c) / (2.0 * w)) ** 2
    return total


@njit(cache=True)
def slope_factor(block, x):
    """s(x) = h'(x) / 1.35: what gravity multiplies (``cos(3x)`` exactly for the standard terrain)."""
    if block[0] == MOUNTAINCAR:
        return math.cos(3 * x)
    total = 0.0
    for i in range(int(block[1])):
        c, h, w = block[2 + 3 * i], block[3 + 3 * i], block[4 + 3 * i]
        if abs(x - c) <= w:
            total += -h * (np.pi / (2.0 * w)) * np.sin(np.pi * (x - c) / w)
    return total / SLOPE_SCALE
