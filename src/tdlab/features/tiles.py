"""Tile coding exactly as Richard Sutton's ``tiles3`` software computes it (S&B 2018 §9.5.4).

What ``tiles3`` does
--------------------
``tiles(iht, numtilings, floats)`` quantises each float once,
``q_j = floor(f_j · numtilings)``, and then for each tiling ``t = 0 … n−1``
forms the coordinate tuple::

    coords = (t, (q_0 + t) // n, (q_1 + 3t) // n, (q_2 + 5t) // n, …)

(the offset of dimension j is ``(2j + 1)·t``: the displacement vector 1, 3,
5, … of §9.5.4, so the tilings are asymmetrically offset).  The tuple is then
looked up in the index hash table (IHT): a tuple seen before gets its index
back, a new one gets the next free index (the number of tuples stored so far),
and once the table holds ``size`` tuples a new tuple gets
``hash(coords) % size`` — CPython's own hash of a tuple of ints — and the
table counts that call as overfull.  Indices are therefore labels in order of
first appearance; a tile's weight is ``w[a, index]``.

This module is that algorithm compiled with numba, for one agent's IHT held
as plain arrays (so the compiled engine can stack a population of them, and
resume/Ray keep them with the agent's other arrays):

* ``keys``   (size, D+1) int64: row i holds the coordinates of tile index i
  (rows at and beyond the count are unused);
* ``slots``  (capacity,) int64: an open-addressing table (linear probing,
  capacity a power of two ≥ 2·size) mapping a coordinate tuple to its row,
  −1 where empty.  It is only an accelerator: indices are those of ``keys``,
  i.e. ``tiles3``'s insertion order;
* ``counts`` (2,) int64: ``counts[COUNT]`` tuples stored, ``counts[OVERFULL]``
  lookups that found the table full (``IHT.overfullCount``).

The hash
--------
``tiles3`` calls Python's ``hash(tuple(coords))``.  For Python ≥ 3.8 on a
64-bit build that is CPython's ``tuplehash`` (Objects/tupleobject.c), an
xxHash-style mix of the items' hashes, and an int's hash is its value modulo
the Mersenne prime 2**61 − 1 with the sign kept (and −1 replaced by −2,
because −1 means "error" in C).  :func:`int_hash` and :func:`tuple_hash`
reproduce both bit for bit for int64 coordinates (tested against ``hash``).
On a 32-bit Python (e.g. a Raspberry Pi 2's OS) ``hash`` differs, so tdlab's
runtime carries its own copy of the 64-bit hash instead of calling ``hash``.

Scaling (tdlab's convention, see docs/features.md)
--------------------------------------------------
``tiles3`` takes floats already scaled so that one unit is one tile width.
tdlab passes ``f_j = tiles_j · obs_j / (high_j − low_j)``: ``tiles_j`` tiles
across ``[low_j, high_j]``, as the book's Mountain Car code does.  The
observation is **not** shifted by ``low_j`` (the book does not shift either;
the tilings are infinite, so a shift only relabels tiles).

Evaluation does not change the table
------------------------------------
While learning, a lookup inserts new tuples (``insert=True``).  The greedy
test phase, evaluation episodes, ``load_agent(...).act``, plots and the
runtime look tiles up **without** changing the table (``insert=False``): a
stored tuple gives its index; a new tuple gives ``hash % size`` if the table is
full (as ``tiles3`` would) and otherwise −1, "no tile", which contributes
nothing to q.  That is the value ``tiles3`` would give too: the index it would
hand out (the count) has never been updated, so its weights are still the
initial 0 (linear learners start from w = 0: the schema requires
``learner.q_init: 0``; an optimistic w₀ ≠ 0 would need −1 to read w₀ instead).  A lookup that does not insert does not count as overfull either.
So a trained agent's greedy choice depends on its observation alone, never
on what it was asked before, and training is the same with or without
evaluation episodes.

Coordinates are int64: a scaled value with ``|f_j · tilings| ≥ 2**62``
(about 4.6e18 tile widths away; only an absurd observation) is clipped there,
where Python's unbounded ints would go on; a NaN is read as 0.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from tdlab.errors import UserError

COUNT = 0  # counts[COUNT]: coordinate tuples stored in the table
OVERFULL = 1  # counts[OVERFULL]: lookups that found the table full (tiles3's overfullCount)

#: ``_PyHASH_MODULUS`` of a 64-bit CPython: an int's hash is its value modulo this Mersenne prime.
HASH_MODULUS = (1 << 61) - 1
#: CPython's xxHash primes and constants of ``tuplehash`` (64-bit build).
XXPRIME_1 = 11400714785074694791
XXPRIME_2 = 14029467366897019727
XXPRIME_5 = 2870177450012600261
LENGTH_MANGLE = XXPRIME_5 ^ 3527539
MINUS_ONE_TUPLE_HASH = 1546275796  # what tuplehash returns instead of −1

#: Scaled coordinates are clipped to ±this (int64 arithmetic; see the module docstring).
COORD_LIMIT = float(1 << 62)

_M = np.int64(HASH_MODULUS)
_P1 = np.uint64(XXPRIME_1)
_P2 = np.uint64(XXPRIME_2)
_P5 = np.uint64(XXPRIME_5)
_MANGLE = np.uint64(LENGTH_MANGLE)
_ALL_ONES = np.uint64(0xFFFFFFFFFFFFFFFF)
_R31 = np.uint64(31)
_R33 = np.uint64(33)


def slot_capacity(size: int) -> int:
    """Slots of the open-addressing table for an IHT of ``size``: the smallest power of two ≥ 2·size."""
    capacity = 1
    while capacity < 2 * size:
        capacity *= 2
    return capacity


def new_table(size: int, n_dims: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An empty IHT of ``size`` tiles for ``n_dims``-dimensional observations: ``(keys, slots, counts)``."""
    keys = np.zeros((size, n_dims + 1), dtype=np.int64)
    slots = np.full(slot_capacity(size), -1, dtype=np.int64)
    counts = np.zeros(2, dtype=np.int64)
    return keys, slots, counts


@njit(cache=True)
def int_hash(x):
    """CPython's ``hash(x)`` of an int64 ``x`` on a 64-bit build: ``±(|x| mod (2**61 − 1))``, −1 → −2."""
    if x >= 0:
        return x % _M
    # |x| mod M without forming |x| (−2**63 has no int64 negation): |x| = (−(x + 1)) + 1.
    h = -(((-(x + 1)) % _M + 1) % _M)
    if h == -1:
        h = -2
    return h


@njit(cache=True)
def tuple_hash(coords):
    """CPython ≥ 3.8's ``hash(tuple(coords))`` (64-bit ``tuplehash``) of an int64 array, as an int64."""
    acc = _P5
    for i in range(coords.shape[0]):
        lane = np.uint64(int_hash(coords[i]))  # two's complement, as C's cast to Py_uhash_t
        acc = acc + lane * _P2
        acc = (acc << _R31) | (acc >> _R33)
        acc = acc * _P1
    acc = acc + (np.uint64(coords.shape[0]) ^ _MANGLE)
    if acc == _ALL_ONES:
        return np.int64(MINUS_ONE_TUPLE_HASH)
    return np.int64(acc)


@njit(cache=True)
def python_mod(h, size):
    """``h % size`` with Python's sign rule (the result has the sign of ``size`` ≥ 1)."""
    r = h % size
    if r < 0:
        r += size
    return r


@njit(cache=True)
def _same(keys, row, coords):
    for j in range(coords.shape[0]):
        if keys[row, j] != coords[j]:
            return False
    return True


@njit(cache=True)
def tile_index(keys, slots, counts, coords, insert):
    """The IHT's index of ``coords``: tiles3's ``IHT.getindex`` (``insert``), or the same without changing the table.

    ``insert=True`` is ``getindex(tuple(coords))``: a stored tuple's index, else
    the next free index (stored), else — the table full — ``hash % size`` and
    one more overfull count.  ``insert=False`` changes nothing: a stored
    tuple's index, else ``hash % size`` when full, else −1 (no tile).
    """
    size = keys.shape[0]
    h = tuple_hash(coords)
    mask = slots.shape[0] - 1
    p = np.int64(np.uint64(h) & np.uint64(mask))
    while True:
        row = slots[p]
        if row < 0:
            break
        if _same(keys, row, coords):
            return row
        p = (p + 1) & mask
    count = counts[COUNT]
    if count >= size:
        if insert:
            counts[OVERFULL] += 1
        return python_mod(h, size)
    if not insert:
        return np.int64(-1)
    for j in range(coords.shape[0]):
        keys[count, j] = coords[j]
    slots[p] = count
    counts[COUNT] = count + 1
    return count


@njit(cache=True)
def rebuild_slots(keys, count, slots):
    """Fill ``slots`` (all −1 first) from the first ``count`` rows of ``keys``: the table a run folder implies.

    Indices stay those of ``keys``; used when a trained agent is loaded, so a
    damaged ``slots`` array in a file can never make a lookup loop.
    """
    slots[:] = -1
    mask = slots.shape[0] - 1
    for row in range(count):
        p = np.int64(np.uint64(tuple_hash(keys[row])) & np.uint64(mask))
        while slots[p] >= 0:
            p = (p + 1) & mask
        slots[p] = row


@njit(cache=True)
def quantise(obs, tiles, widths, tilings, qfloats):
    """``qfloats[j] = floor(f_j · tilings)`` with ``f_j = tiles_j · obs_j / widths_j`` (clipped to int64 range)."""
    for j in range(obs.shape[0]):
        f = tiles[j] * obs[j] / widths[j]
        v = np.floor(f * tilings)
        if not v == v:
            v = 0.0
        v = min(max(v, -COORD_LIMIT), COORD_LIMIT)
        qfloats[j] = np.int64(v)


@njit(cache=True)
def tiling_coords(qfloats, tilings, tiling, coords):
    """``coords = [t] + [(q_j + (2j+1)·t) // tilings]``: tiles3's tuple of tiling ``t`` (Python floor division)."""
    coords[0] = tiling
    b = tiling
    for j in range(qfloats.shape[0]):
        coords[j + 1] = (qfloats[j] + b) // tilings
        b += 2 * tiling


@njit(cache=True)
def active_tiles(obs, tiles, widths, keys, slots, counts, insert, qfloats, coords, out):
    """Write the ``tilings = out.shape[0]`` active tile indices of ``obs`` into ``out`` (int64), tiling by tiling.

    ``tiles3.tiles(iht, tilings, [tiles_j · obs_j / widths_j for j])`` when
    ``insert`` (learning); the non-inserting lookup of :func:`tile_index`
    otherwise (−1 for a tile the table has never stored while it has room).
    ``qfloats`` (D,) and ``coords`` (D+1,) are int64 scratch arrays.
    """
    tilings = out.shape[0]
    quantise(obs, tiles, widths, tilings, qfloats)
    for t in range(tilings):
        tiling_coords(qfloats, tilings, t, coords)
        out[t] = tile_index(keys, slots, counts, coords, insert)


@njit(cache=True)
def encode(s, F, x, insert):
    """The engine-part form of :func:`active_tiles`: ``F = (tiles, widths, keys, slots, counts, qfloats, coords)``.

    Writes the active tiles of ``s`` into the int64 array ``x`` and returns it
    (phi, the learner's input).  Unlike the other encoders it needs ``insert``
    (learning or only looking up), which the kernel's ``encode(s, F, x)`` does
    not pass yet; the python path calls it with one agent's tuple.
    """
    tiles, widths, keys, slots, counts, qfloats, coords = F
    active_tiles(s, tiles, widths, keys, slots, counts, insert, qfloats, coords, x)
    return x


# ----------------------------------------------------------------------------- an agent's tile coding


class TileCoding:
    """How one agent's observations become ``tiles3``'s floats: ``f_j = tiles_j · obs_j / widths_j``.

    ``widths_j = high_j − low_j`` of ``features.low``/``high`` (default: the
    observation space's bounds).  Fixed by the study; the learned part (the
    IHT) lives in the agent's ``iht_*`` arrays.
    """

    def __init__(self, tilings: int, tiles: np.ndarray, widths: np.ndarray, low: np.ndarray, high: np.ndarray):
        self.tilings = int(tilings)
        self.tiles = np.ascontiguousarray(tiles, dtype=np.float64)
        self.widths = np.ascontiguousarray(widths, dtype=np.float64)
        self.low = np.asarray(low, dtype=np.float64)
        self.high = np.asarray(high, dtype=np.float64)


def tile_coding(features, obs_dim: int, bounds_of) -> TileCoding:
    """The :class:`TileCoding` of ``features`` (a ``TilesFeatures``) for ``obs_dim``-dimensional observations.

    ``bounds_of() → (low, high, dtype)`` gives the observation space's bounds,
    asked only when the study gives none.  Refuses (naming the key) bounds or
    ``tiles`` of the wrong length and unbounded dimensions without bounds.
    """
    if features.low is not None:
        if len(features.low) != obs_dim:
            raise UserError(f"features.low: the observations have {obs_dim} dimensions, got {len(features.low)} "
                            "bounds")
        low, high = np.asarray(features.low, float), np.asarray(features.high, float)
    else:
        low, high, _ = bounds_of()
        low = np.asarray(low, dtype=np.float64).reshape(-1)
        high = np.asarray(high, dtype=np.float64).reshape(-1)
        unbounded = [j for j in range(obs_dim) if not (np.isfinite(low[j]) and np.isfinite(high[j]))]
        if unbounded:
            raise UserError(f"features.low: tile coding spreads features.tiles tiles across [low, high], but the "
                            f"observation space's dimension(s) {', '.join(map(str, unbounded))} are unbounded; "
                            "give features.low and features.high (one number per dimension)")
    if isinstance(features.tiles, list):
        if len(features.tiles) != obs_dim:
            raise UserError(f"features.tiles: the observations have {obs_dim} dimensions, got "
                            f"{len(features.tiles)} entries")
        counts = np.asarray(features.tiles, dtype=np.float64)
    else:
        counts = np.full(obs_dim, float(features.tiles))
    return TileCoding(features.tilings, counts, high - low, low, high)


# ----------------------------------------------------------------------------- the compiled engine's part
# Role "encoder" (see tdlab.engine.parts).  The kernel's F is
# ``(tiles, widths, keys, slots, counts, tilings)``; the input buffer holds the
# ``tilings`` active indices followed by the coder's int64 scratch (qfloats,
# coords), so the loop allocates nothing per step.

#: The learner's input is the array of active indices, a part of ``x`` (the loop swaps the buffers).
WRITES_X = True


def make_input(w, F, obs_dim):
    """``tilings`` active indices, then ``obs_dim`` + ``obs_dim + 1`` int64 of scratch."""
    return np.full(F[5] + 2 * obs_dim + 1, -1, dtype=np.int64)


# Inlined at numba IR level, as every part that returns an array (here a view of ``x``): the kernel runs
# without reference counting and numba compiles a callee with its caller's choice (and caches it by
# signature alone), so a compiled call shared by the kernel and a counting caller would free or leak
# the array it returns.
@njit(cache=True, inline="always")
def kernel_encode(s, F, x, learning):
    """The active tiles of ``s`` (new tiles enter the table only while ``learning``), a view of ``x``."""
    tiles, widths, keys, slots, counts, tilings = F
    d = s.shape[0]
    out = x[:tilings]
    # Exact slices: x may be longer (the kernel pads the rows of agents with fewer tilings).
    active_tiles(s, tiles, widths, keys, slots, counts, learning, x[tilings:tilings + d],
                 x[tilings + d:tilings + 2 * d + 1], out)
    return out
