"""Run an exported tdlab policy anywhere: one file, the Python standard library only.

This module imports nothing outside the standard library (no numpy, no tdlab)
and works on Python 3.8 or newer, so it can be copied alone onto a small
computer next to a policy file written by ``tdlab export``::

    from runtime import Policy            # or: from tdlab.runtime import Policy

    policy = Policy.load("policy.json")   # PolicyError if the file is malformed
    a = policy.act([position, velocity])  # index of the greedy action
    policy.action_names[a]                # e.g. "right"
    policy.q_values([position, velocity]) # q(s, a) for every action, a list of floats

or from a shell: ``python runtime.py policy.json 0.1 -0.02`` prints the greedy
action's index and name, and ``python runtime.py drive policy.json --robot
ROBOT`` drives a robot with it (the ``device`` folder beside this file; see
``tdlab/device/__init__.py`` and docs/robot-hardware.md).

The greedy action is ``argmax_a q(s, a)``; on ties the lowest index wins, as in
``tdlab.agent.TrainedAgent.act``.  An observation of the wrong length, or with a
value that is not a finite number, raises :class:`ObservationError`.

Agreement with tdlab
--------------------
* Tabular policies (``bins``, ``discrete``) reproduce tdlab bit for bit: the bin
  of each dimension is computed with the same floating-point operations in the
  same order as ``tdlab.features.bins.bin_index``, and the Q-table's floats
  round-trip exactly through JSON, so ``q_values`` and ``act`` equal tdlab's,
  also far outside the bounds (both clip before converting to an integer).
* Tile-coded policies (``tiles``) reproduce tdlab bit for bit: the same
  floating-point operations give the same tiles (``tiles3``'s), the table's
  coordinates are integers, and ``q(s, a)`` is summed over the active tiles in
  tiling order as ``tdlab.learners.sparse_linear.value`` sums it.
* Linear policies (``random_units``, ``polynomial``, ``fourier``, ``rbf``) agree to
  about 1e-12, not bit for bit: the features are computed with the same operations
  in the same order, but tdlab computes ``cos`` with its own vectorised routine
  (within ~2.2e-16 of ``math.cos``) and ``exp`` may differ in the last bit; it sums the dot product ``x(s)ᵀ w_a`` in a re-associated
  (vectorised) order.  ``act`` therefore equals tdlab's choice except where the
  two best actions' values are tied to within about ``1e-12 · Σ_i |w[a][i]|``.

The file format (version 1)
---------------------------
A JSON object (files are plain ASCII; numbers are written with ``repr`` so
every float round-trips exactly; NaN and infinities are not allowed)::

    {
      "format": "tdlab-policy",        exactly this string
      "version": 1,                    this runtime reads version 1
      "tdlab_version": "0.1.0",        the tdlab that wrote the file
      "env_id": "MountainCar-v0",      the Gymnasium environment it was trained on
      "study": "mountaincar",          the study's name
      "label": "learner.alpha=0.1",    the configuration's label (optional)
      "agent": 3,                      the agent's index in its run folder
      "observation": ["position (m)", "velocity (m/step)"],   one name per dimension
      "n_actions": 3,
      "action_names": ["left", "none", "right"],              one name per action
      "features": {...},               how an observation becomes a state or features
      "q_table": [[...], ...]          tabular policies: q_table[s][a] = Q(s, a)
      "weights": [[...], ...]          linear policies:  weights[a][i]
    }

``features`` is one of

* ``{"kind": "bins", "bins": [n_0, ...], "low": [...], "high": [...]}``: dimension
  ``j`` is cut into ``n_j`` equal bins over ``[low_j, high_j]``; bin
  ``k = int((x - low) * n / (high - low))`` if ``x > low`` else 0 (multiplied
  before dividing, so a value on an edge lands exactly on it), clipped to
  ``n - 1`` (values outside the bounds fall into the edge bins); the state is
  the row-major flattening of the bins, ``s = (k_0 · n_1 + k_1) · n_2 + …``, and
  ``q_table`` has ``n_0 · n_1 · …`` rows of ``n_actions`` values.
* ``{"kind": "discrete", "n_states": N}``: the observation is the state index
  itself (an integer ``0 … N-1``, or a one-element sequence holding it);
  ``observation`` has one name and ``q_table`` has ``N`` rows.
* ``{"kind": "random_units", "activation": "cos" | "sigmoid" | "tanh", "W": [[...], ...],
  "b": [...]}``: features ``x_i = f(b_i + Σ_j W[i][j] · s_j)`` (``W`` has one row of
  ``len(observation)`` numbers per unit, ``b`` one number per unit), and
  ``q(s, a) = Σ_i weights[a][i] · x_i``; ``weights`` has ``n_actions`` rows of one
  number per unit; an optional ``"scale"`` multiplies every feature (scikit-learn's
  ``RBFSampler`` factor ``sqrt(2 / units per group)``, ``rbf_sampler_scale``).
* ``{"kind": "polynomial", "exponents": [[...], ...]}``: ``x_i = Π_j s_j ** c_ij``
  (whole exponents ``0 <= c_ij <= 64``, one row of ``len(observation)`` per feature).
* ``{"kind": "fourier", "coefficients": [[...], ...]}``: ``x_i = cos(π Σ_j c_ij u_j)`` with
  ``u_j = (s_j + 1) / 2``.
* ``{"kind": "rbf", "centres": [[...], ...], "widths": [...]}``:
  ``x_i = exp(−Σ_j ((s_j − c_ij) / σ_j)² / 2)``, one width ``σ_j`` per dimension.

* ``{"kind": "tiles", "tilings": n, "tiles": [k_0, ...], "low": [...], "high": [...],
  "iht_size": N, "coordinates": [[t, c_1, ...], ...], "overfull": m}``: tile coding as
  Sutton's ``tiles3`` computes it.  Dimension ``j`` is scaled to
  ``f_j = k_j * s_j / (high_j - low_j)`` (not shifted by ``low_j``), quantised to
  ``q_j = floor(f_j * n)``, and tiling ``t`` (``0 ... n-1``) gives the coordinates
  ``(t, (q_0 + t) // n, (q_1 + 3t) // n, (q_2 + 5t) // n, ...)``.  ``coordinates[i]``
  is the tuple of tile ``i`` (the index hash table learned in training, in index
  order, at most ``N`` rows).  A tuple not in the table is tile
  ``hash(tuple) % N`` if the table is full (``len(coordinates) == N``), with
  CPython's 64-bit tuple hash (computed here by :func:`tuple_hash`, so a 32-bit
  Python gives the same tiles), and otherwise no tile (it contributes nothing).
  ``q(s, a) = Σ_t weights[a][tile_t]``; ``weights`` has ``N`` numbers per action;
  ``overfull`` (optional) is how many lookups found the table full in training.
  A tile appearing twice counts twice.

Every dense kind may carry ``"normalize": {"kind": "none" | "bounds" | "standardize",
"shift": [...], "scale": [...]}``: the observation is first scaled to
``s_j = (o_j − shift_j) / scale_j`` (``bounds``: then clipped to [−1, 1]); without it
(or with ``none``) the raw observation is used.  ``weights`` has one number per feature.

A tabular file has ``q_table`` and no ``weights``; a linear file the reverse.
Readers ignore other keys.  Every mistake is reported as :class:`PolicyError`
naming the field, e.g. ``q_table[7]: has 2 values but n_actions is 3``.
"""

from __future__ import annotations

import array
import json
import math
import operator
import os
import re
import reprlib
import sys

FORMAT = "tdlab-policy"
VERSION = 1
FEATURE_KINDS = ("bins", "discrete", "random_units", "polynomial", "fourier", "rbf", "tiles")
DENSE_KINDS = ("random_units", "polynomial", "fourier", "rbf")
LINEAR_KINDS = DENSE_KINDS + ("tiles",)
NORMALIZATIONS = ("none", "bounds", "standardize")
ACTIVATIONS = ("cos", "sigmoid", "tanh")

__all__ = ["Policy", "PolicyError", "ObservationError", "FORMAT", "VERSION"]


#: Largest policy file :meth:`Policy.load` reads by default (a 10⁶-state, 3-action table is ~60 MB).
MAX_POLICY_BYTES = 256 * 1024 * 1024
#: Deepest bracket nesting of a policy file (the format itself needs 3: features.W[i][j]).
MAX_POLICY_DEPTH = 8
#: Largest exponent of a polynomial policy (tdlab's ``features.order`` is at most 10): ``s ** c`` is
#: computed by ``c`` products, as tdlab computes it, so ``c = 10**9`` would take a minute per action.
MAX_POLYNOMIAL_EXPONENT = 64
#: JSON values a policy file may hold outside its tables (names, bounds, ``b``), beyond one per 16 bytes
#: of the file: each is a Python object of some 30-60 bytes, so a file of ``[],[],…`` cannot take 20× its size.
MAX_POLICY_ITEMS = 100000
#: Tables (lists of lists of numbers) of at least this many characters are read into flat arrays of
#: floats, a slice of the text at a time, instead of a Python object per number.
COMPACT_TABLE_CHARS = 4096
_SLICE_CHARS = 1 << 16


class PolicyError(ValueError):
    """A policy file (or mapping) that is malformed or inconsistent; the message names the field."""


class ObservationError(ValueError):
    """An observation the policy cannot act on: wrong length, not a number, or not finite."""


# ----------------------------------------------------------------------------- checking a file


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


_REPR = reprlib.Repr()  # bounded: a few items per container, a few levels, short strings
_REPR.maxlevel = 3
_REPR.maxdict = _REPR.maxlist = _REPR.maxtuple = _REPR.maxset = 4
_REPR.maxstring = _REPR.maxother = 60
_REPR.maxlong = 30


def _describe(value) -> str:
    """A short excerpt of ``value`` for a message (at most 60 characters, in bounded time)."""
    text = " ".join(_REPR.repr(value).split())
    return text if len(text) <= 60 else text[:57] + "..."


def _shorten(text: str, limit: int = 160) -> str:
    text = " ".join(text.split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


_JSON_ESCAPE = re.compile(r"\\.", re.DOTALL)  # removed first, so a string is then just "[^"]*"
_JSON_STRING = re.compile(r'"[^"]*"')
_JSON_INNERMOST = re.compile(r"\[[^\[\]{}]*\]|\{[^\[\]{}]*\}")


def json_depth_exceeds(text: str, max_depth: int) -> bool:
    """Whether JSON ``text`` nests brackets deeper than ``max_depth`` (strings ignored), without parsing it.

    Each pass replaces the innermost brackets (in C, through ``re``), so the check
    takes at most ``max_depth`` linear passes however the text is built.
    """
    flat = _JSON_STRING.sub("0", _JSON_ESCAPE.sub("", text))  # linear: no backtracking on any input
    for _ in range(max_depth + 1):
        flat, replaced = _JSON_INNERMOST.subn("0", flat)
        if not replaced:
            return False  # nothing left to unwrap (unmatched brackets are the JSON parser's to report)
    return True


class _Checker:
    """Field checks whose errors name the file and the field."""

    def __init__(self, source: str):
        self.source = source

    def fail(self, field: str, message: str) -> PolicyError:
        return PolicyError("{}: {}: {}".format(self.source, field, message))

    def get(self, mapping: dict, key: str, where: str = ""):
        if key not in mapping:
            raise self.fail(where + key, "missing (a required key of a tdlab-policy file)")
        return mapping[key]

    def string(self, value, field: str) -> str:
        if not isinstance(value, str):
            raise self.fail(field, "must be a string (got {})".format(_describe(value)))
        return value

    def integer(self, value, field: str, minimum: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(field, "must be an integer (got {})".format(_describe(value)))
        if value < minimum:
            raise self.fail(field, "must be at least {} (got {})".format(minimum, value))
        return value

    def number(self, value, field: str) -> float:
        if not _is_number(value):
            raise self.fail(field, "must be a number (got {})".format(_describe(value)))
        try:
            result = float(value)
        except OverflowError:
            raise self.fail(field, "must be a finite number (got {})".format(_describe(value))) from None
        if not math.isfinite(result):
            raise self.fail(field, "must be a finite number (got {})".format(result))
        return result

    def array(self, value, field: str, length=None, what: str = "") -> list:
        if isinstance(value, _Table):
            raise self.fail(field, "must be a list of single values (got a table of {} rows)".format(value.rows))
        if not isinstance(value, list):
            raise self.fail(field, "must be a list (got {})".format(_describe(value)))
        if length is not None and len(value) != length:
            raise self.fail(field, "has {} entries but {}".format(len(value), what or "needs {}".format(length)))
        if length is None and not value:
            raise self.fail(field, "must not be empty")
        return value

    def numbers(self, value, field: str, length=None, what: str = "") -> list:
        return [self.number(v, "{}[{}]".format(field, i))
                for i, v in enumerate(self.array(value, field, length, what))]

    def row_count(self, value, field: str) -> int:
        """Rows of a table (a list, or a :class:`_Table` still in the text); it must not be empty."""
        if isinstance(value, _Table):
            return value.rows
        return len(self.array(value, field))

    def rows(self, value, field: str):
        """``(i, row)`` of a table: a list's items, or a :class:`_Table`'s rows parsed a slice at a time."""
        if isinstance(value, _Table):
            return enumerate(row for rows in value.parsed_slices(self, field) for row in rows)
        return enumerate(value)

    def _compact_matrix(self, table: "_Table", field: str, columns: int, columns_what: str) -> "_Rows":
        """A :class:`_Table`'s rows as one flat array of floats, checked a slice at a time (C-level passes)."""
        result, first = array.array("d"), 0
        for rows in table.parsed_slices(self, field):
            try:
                if all(type(row) is list and len(row) == columns for row in rows):
                    values = [v for row in rows for v in row]
                    if all(type(v) is float or type(v) is int for v in values):
                        block = array.array("d", values)
                        if all(map(math.isfinite, block)):
                            result.extend(block)
                            first += len(rows)
                            continue
            except OverflowError:  # an integer too large for a float: named below
                pass
            for i, row in enumerate(rows):  # a bad value in this slice: find and name it
                result.extend(self.row(row, "{}[{}]".format(field, first + i), columns, columns_what))
            first += len(rows)
        return _Rows(result, columns)

    def row(self, row, where: str, columns: int, columns_what: str) -> list:
        """One row of a table: a list of ``columns`` finite numbers, as floats."""
        if not isinstance(row, list):
            raise self.fail(where, "must be a list (got {})".format(_describe(row)))
        if len(row) != columns:
            raise self.fail(where, "has {} values but {}".format(len(row), columns_what))
        return [self.number(v, "{}[{}]".format(where, j)) for j, v in enumerate(row)]

    def matrix(self, value, field: str, rows: int, rows_what: str, columns: int, columns_what: str):
        """``rows`` rows of ``columns`` finite numbers: lists of floats, or a :class:`_Rows` for a :class:`_Table`."""
        if isinstance(value, _Table):
            if value.rows != rows:
                raise self.fail(field, "has {} entries but {}".format(value.rows, rows_what or "needs {}".format(rows)))
            return self._compact_matrix(value, field, columns, columns_what)
        table = self.array(value, field, rows, rows_what)
        return [self.row(row, "{}[{}]".format(field, i), columns, columns_what) for i, row in enumerate(table)]


class _Table:
    """A list of lists of numbers left in the file's text (``text[start:end]``) until a field asks for it.

    Its rows are parsed a slice of about :data:`_SLICE_CHARS` characters at a
    time with :func:`json.loads` (the same numbers, the same errors) and kept
    as floats in one flat array (:class:`_Rows`): 8 bytes a number, where a
    Python list of floats takes 32 and more.
    """

    __slots__ = ("text", "start", "end", "rows")

    def __init__(self, text: str, start: int, end: int):
        self.text, self.start, self.end = text, start, end
        self.rows = text.count("[", start, end) - 1

    def __repr__(self) -> str:
        return "[[...] x {}]".format(self.rows)

    def parsed_slices(self, check: "_Checker", field: str):
        """Lists of rows as :func:`json.loads` reads them; a malformed slice is a :class:`PolicyError` naming ``field``."""
        text, pos, end = self.text, self.start + 1, self.end - 1  # inside the outer brackets
        first = True
        while pos < end:
            cut = text.find("]", min(pos + _SLICE_CHARS, end), end)
            cut = end if cut < 0 else cut + 1
            piece = text[pos:cut].strip()
            if not piece:  # only the white space before the closing bracket
                break
            if not first:
                if not piece.startswith(","):
                    raise check.fail(field, "not valid JSON (rows not separated by commas)")
                piece = piece[1:]
            try:
                rows = json.loads("[" + piece + "]")
            except (ValueError, RecursionError) as exc:
                raise check.fail(field, "not valid JSON ({})".format(_shorten(str(exc)))) from None
            yield rows
            first, pos = False, cut


class _Rows:
    """Rows of ``columns`` floats over one flat ``array('d')``; row ``i`` is a zero-copy view of floats."""

    __slots__ = ("_view", "columns", "_n")

    def __init__(self, flat, columns: int):
        self._view = memoryview(flat)
        self.columns, self._n = columns, len(flat) // columns

    def __len__(self) -> int:
        return self._n

    def __getitem__(self, i: int):
        if i < 0:
            i += self._n
        if not 0 <= i < self._n:
            raise IndexError("row {} of {}".format(i, self._n))
        c = self.columns
        return self._view[i * c:(i + 1) * c]

    def __iter__(self):
        for i in range(self._n):
            yield self[i]


_TABLE_OR_STRING = re.compile(r'"[^"]*"|\[\s*\[')  # in the text with escapes blanked: strings are "[^"]*"
_TABLE_START = re.compile(r"\[\s*\[")
_TABLE_END = re.compile(r"\]\s*\]")
_NOT_IN_TABLE = re.compile(r'[{}"]')


def _compact_tables(text: str, token: str):
    """(the text with every long table replaced by ``{"token": k}``, the :class:`_Table` list).

    Works on a copy of the text with every escape ``\\x`` blanked to two
    characters (offsets unchanged), where a string is ``"[^"]*"``: a table is
    looked for only outside strings, and no pattern repeats a group (linear, no
    backtracking stack on any input).
    """
    flat = _JSON_ESCAPE.sub("__", text)
    tables, pieces, pos, done = [], [], 0, 0
    ending = opening = None  # the next "]]" and the next "[[" after a candidate (each searched once: linear)
    while True:
        match = _TABLE_OR_STRING.search(flat, pos)
        if match is None:
            break
        start = match.start()
        if flat[start] == '"':
            pos = match.end()
            continue
        if ending is None or ending.start() < start:
            ending = _TABLE_END.search(flat, start)
            if ending is None:
                break  # no table closes after here
        if opening is None or opening.start() <= start:
            opening = _TABLE_START.search(flat, start + 1)
        end = ending.end()
        pos = start + 1
        if end - start < COMPACT_TABLE_CHARS or (opening is not None and opening.start() < end):
            continue  # short, or deeper than a list of rows: left to the JSON parser
        if _NOT_IN_TABLE.search(flat, start, end) or flat.count("[", start, end) != flat.count("]", start, end):
            continue
        tables.append(_Table(text, start, end))
        pieces.append(text[done:start])
        pieces.append('{{"{}": {}}}'.format(token, len(tables) - 1))
        pos = done = end
    del flat
    if not tables:
        return text, tables
    pieces.append(text[done:])
    return "".join(pieces), tables


def json_items_bound(text: str) -> int:
    """An upper bound of the values in JSON ``text`` (a value follows each ``[``, ``{``, ``,`` or ``:``, or none)."""
    return 1 + sum(text.count(c) for c in "[{,:")


# ----------------------------------------------------------------------------- the policy


def _exp(z: float) -> float:
    """``e**z``, infinite on overflow like numpy's (``math.exp`` raises instead)."""
    try:
        return math.exp(z)
    except OverflowError:
        return math.inf


def _dot(row, values, start: float) -> float:
    """``start + Σ_j row[j] · values[j]``, summed in index order."""
    z = start
    for j in range(len(values)):
        z += row[j] * values[j]
    return z


def _product(exponents, values) -> float:
    """``Π_j values[j] ** exponents[j]`` by repeated products, dimension by dimension (as tdlab multiplies)."""
    x = 1.0
    for j in range(len(values)):
        for _ in range(int(exponents[j])):
            x *= values[j]
    return x


def _squared_distance(centre, values, widths) -> float:
    """``Σ_j ((values[j] − centre[j]) / σ_j)²``."""
    total = 0.0
    for j in range(len(values)):
        d = (values[j] - centre[j]) * (1.0 / widths[j])
        total += d * d
    return total


#: tdlab.features.tiles: scaled coordinates are clipped to ±2**62 (int64 arithmetic there).
COORD_LIMIT = float(1 << 62)
_MASK64 = (1 << 64) - 1
_HASH_MODULUS = (1 << 61) - 1  # a 64-bit CPython's _PyHASH_MODULUS


def int_hash(x: int) -> int:
    """A 64-bit CPython's ``hash(x)`` of an int: ``±(|x| mod (2**61 − 1))``, and −1 becomes −2."""
    h = abs(x) % _HASH_MODULUS
    if x < 0:
        h = -h
    return -2 if h == -1 else h


def tuple_hash(values) -> int:
    """A 64-bit CPython ≥ 3.8's ``hash(tuple(values))`` of ints (its ``tuplehash``), on any Python.

    ``tiles3`` hashes with Python's own ``hash``, which on a 32-bit build (a
    Raspberry Pi 2's OS) is a different function; this is the 64-bit one tdlab
    trained with, in plain integer arithmetic modulo 2**64.
    """
    acc = 2870177450012600261  # _PyHASH_XXPRIME_5
    for x in values:
        lane = int_hash(x) & _MASK64
        acc = (acc + lane * 14029467366897019727) & _MASK64  # _PyHASH_XXPRIME_2
        acc = ((acc << 31) | (acc >> 33)) & _MASK64  # rotate left 31 bits
        acc = (acc * 11400714785074694791) & _MASK64  # _PyHASH_XXPRIME_1
    acc = (acc + (len(values) ^ (2870177450012600261 ^ 3527539))) & _MASK64
    if acc == _MASK64:
        return 1546275796
    return acc - (1 << 64) if acc >= 1 << 63 else acc


def _cos(z: float) -> float:
    return math.cos(z)


def _sigmoid(z: float) -> float:
    return 1.0 / (1.0 + _exp(-z))


def _tanh(z: float) -> float:
    # The same formula as tdlab's random_units.compute (exact ±1 in the tails).
    return 1.0 - 2.0 / (_exp(2.0 * z) + 1.0)


_ACTIVATION_FUNCTIONS = {"cos": _cos, "sigmoid": _sigmoid, "tanh": _tanh}


class Policy:
    """A greedy policy read from a ``tdlab-policy`` file (see the module docstring)."""

    def __init__(self, data: dict, source: str = "policy"):
        """Check ``data`` (a parsed policy file) and build the policy; :class:`PolicyError` if it is bad."""
        check = _Checker(source)
        if not isinstance(data, dict):
            raise PolicyError("{}: the top level must be a JSON object (got {})".format(source, type(data).__name__))
        fmt = check.get(data, "format")
        if fmt != FORMAT:
            raise check.fail("format", "expected {!r} (got {})".format(FORMAT, _describe(fmt)))
        version = check.get(data, "version")
        if isinstance(version, bool) or not isinstance(version, int) or version != VERSION:
            raise check.fail("version", "this runtime reads version {} (got {})".format(VERSION, _describe(version)))

        self.tdlab_version = check.string(check.get(data, "tdlab_version"), "tdlab_version")
        self.env_id = check.string(check.get(data, "env_id"), "env_id")
        self.study = check.string(check.get(data, "study"), "study")
        self.label = check.string(data["label"], "label") if "label" in data else ""
        self.agent = check.integer(check.get(data, "agent"), "agent", 0)
        self.n_actions = check.integer(check.get(data, "n_actions"), "n_actions", 1)
        names = check.array(check.get(data, "action_names"), "action_names", self.n_actions,
                            "n_actions is {}".format(self.n_actions))
        self._action_names = [check.string(n, "action_names[{}]".format(i)) for i, n in enumerate(names)]
        observation = check.array(check.get(data, "observation"), "observation")
        self._observation_names = [check.string(n, "observation[{}]".format(i)) for i, n in enumerate(observation)]
        self.obs_dim = len(self._observation_names)

        features = check.get(data, "features")
        if not isinstance(features, dict):
            raise check.fail("features", "must be an object (got {})".format(_describe(features)))
        kind = check.get(features, "kind", "features.")
        if kind not in FEATURE_KINDS:
            raise check.fail("features.kind", "must be one of {} (got {})".format(", ".join(FEATURE_KINDS),
                                                                                  _describe(kind)))
        self.kind = kind
        self.tabular = kind not in LINEAR_KINDS
        values_key, other_key = ("q_table", "weights") if self.tabular else ("weights", "q_table")
        if other_key in data:
            raise check.fail(other_key, "a {} policy has {}, not {}".format(kind, values_key, other_key))

        if kind == "bins":
            self._init_bins(check, features)
        elif kind == "discrete":
            if self.obs_dim != 1:
                raise check.fail("observation", "a discrete policy observes one state index, so it needs one name "
                                                "(got {})".format(self.obs_dim))
            self.n_states = check.integer(check.get(features, "n_states", "features."), "features.n_states", 1)
        elif kind == "tiles":
            self.activation, self.normalization = "", "none"
            self._init_tiles(check, features)
        else:
            self._init_normalize(check, features)
            if kind == "random_units":
                self._init_units(check, features)
            else:
                self._init_family(check, features)

        if self.tabular:
            self._q_table = check.matrix(check.get(data, "q_table"), "q_table", self.n_states,
                                         "the features give {} states{}".format(self.n_states, self._grid_text()),
                                         self.n_actions, "n_actions is {}".format(self.n_actions))
        else:
            self._weights = check.matrix(check.get(data, "weights"), "weights", self.n_actions,
                                         "n_actions is {}".format(self.n_actions),
                                         self.n_features, self._features_text)

    def _init_bins(self, check: _Checker, features: dict) -> None:
        bins = check.array(check.get(features, "bins", "features."), "features.bins")
        self._bins = [check.integer(n, "features.bins[{}]".format(j), 1) for j, n in enumerate(bins)]
        what = "features.bins has {}".format(len(self._bins))
        self._low = check.numbers(check.get(features, "low", "features."), "features.low", len(self._bins), what)
        self._high = check.numbers(check.get(features, "high", "features."), "features.high", len(self._bins), what)
        for j, (low, high) in enumerate(zip(self._low, self._high)):
            if not low < high:
                raise check.fail("features.high[{}]".format(j),
                                 "must be greater than features.low[{}] (got low={!r}, high={!r})".format(j, low, high))
        if self.obs_dim != len(self._bins):
            raise check.fail("observation", "names {} dimensions but features.bins has {}".format(
                self.obs_dim, len(self._bins)))
        n_states = 1
        for n in self._bins:
            n_states *= n
        self.n_states = n_states

    def _init_units(self, check: _Checker, features: dict) -> None:
        activation = check.get(features, "activation", "features.")
        if activation not in ACTIVATIONS:
            raise check.fail("features.activation", "must be one of {} (got {})".format(", ".join(ACTIVATIONS),
                                                                                        _describe(activation)))
        self.activation = activation
        self._activate = _ACTIVATION_FUNCTIONS[activation]
        W = check.get(features, "W", "features.")
        self._W = check.matrix(W, "features.W", check.row_count(W, "features.W"), "", self.obs_dim,
                               "observation names {} dimensions".format(self.obs_dim))
        self.n_features = len(self._W)
        self._features_text = "features.W has {} units".format(self.n_features)
        self._b = check.numbers(check.get(features, "b", "features."), "features.b", self.n_features,
                                self._features_text)
        self._unit_scale = check.number(features["scale"], "features.scale") if "scale" in features else 1.0

    def _init_tiles(self, check: _Checker, features: dict) -> None:
        """Tile coding: tilings, tiles per range, bounds, and the learned coordinate → index table."""
        what = "observation names {} dimensions".format(self.obs_dim)
        self.tilings = check.integer(check.get(features, "tilings", "features."), "features.tilings", 1)
        tiles = check.array(check.get(features, "tiles", "features."), "features.tiles", self.obs_dim, what)
        self._tiles = [float(check.integer(k, "features.tiles[{}]".format(j), 1)) for j, k in enumerate(tiles)]
        low = check.numbers(check.get(features, "low", "features."), "features.low", self.obs_dim, what)
        high = check.numbers(check.get(features, "high", "features."), "features.high", self.obs_dim, what)
        for j, (lo, hi) in enumerate(zip(low, high)):
            if not lo < hi:
                raise check.fail("features.high[{}]".format(j),
                                 "must be greater than features.low[{}] (got low={!r}, high={!r})".format(j, lo, hi))
        self._widths = [hi - lo for lo, hi in zip(low, high)]
        self.iht_size = check.integer(check.get(features, "iht_size", "features."), "features.iht_size", self.tilings)
        rows = check.get(features, "coordinates", "features.")
        if not isinstance(rows, (list, _Table)):
            raise check.fail("features.coordinates", "must be a list (got {})".format(_describe(rows)))
        n_rows = rows.rows if isinstance(rows, _Table) else len(rows)
        if n_rows > self.iht_size:
            raise check.fail("features.coordinates", "has {} rows but features.iht_size is {}".format(
                n_rows, self.iht_size))
        table = {}
        for i, row in check.rows(rows, "features.coordinates"):
            where = "features.coordinates[{}]".format(i)
            if not isinstance(row, list) or len(row) != self.obs_dim + 1:
                raise check.fail(where, "must be a list of {} integers (the tiling, then one per dimension; got {})"
                                 .format(self.obs_dim + 1, _describe(row)))
            key = tuple(check.integer(c, "{}[{}]".format(where, j), -(1 << 63)) for j, c in enumerate(row))
            if not 0 <= key[0] < self.tilings:
                raise check.fail(where + "[0]", "the tiling must be 0 ... {} (got {})".format(self.tilings - 1, key[0]))
            if max(key) >= 1 << 63:
                raise check.fail(where, "coordinates must fit in 64 bits (got {})".format(_describe(row)))
            if key in table:
                raise check.fail(where, "repeats features.coordinates[{}]".format(table[key]))
            table[key] = i
        self._table = table
        self.overfull = check.integer(features["overfull"], "features.overfull", 0) if "overfull" in features else 0
        self.n_features = self.iht_size
        self._features_text = "features.iht_size is {}".format(self.iht_size)

    def active_tiles(self, observation) -> list:
        """The ``tilings`` tile indices of ``observation`` (−1: a tile the table does not hold; tiles policies only)."""
        if self.kind != "tiles":
            raise TypeError("active_tiles: a {} policy has no tiles".format(self.kind))
        obs = self._values(observation)
        n = self.tilings
        qfloats = []
        for j in range(len(obs)):
            # The operations of tdlab.features.tiles.quantise, in its order (clip before floor: equal, as
            # floats beyond 2**53 are whole numbers, and math.floor cannot take an infinity).
            v = self._tiles[j] * obs[j] / self._widths[j] * n
            if v != v:
                v = 0.0
            v = min(max(v, -COORD_LIMIT), COORD_LIMIT)
            qfloats.append(math.floor(v))
        full = len(self._table) >= self.iht_size
        result = []
        for t in range(n):
            coords = [t]
            b = t
            for q in qfloats:
                coords.append((q + b) // n)
                b += 2 * t
            key = tuple(coords)
            index = self._table.get(key)
            if index is None:
                index = tuple_hash(key) % self.iht_size if full else -1
            result.append(index)
        return result

    def _init_normalize(self, check: _Checker, features: dict) -> None:
        """``features.normalize``: ``s̃_j = (s_j − shift_j) / scale_j``, clipped to [−1, 1] for ``bounds``."""
        self.activation = ""
        normalize = features.get("normalize", {"kind": "none"})
        if not isinstance(normalize, dict):
            raise check.fail("features.normalize", "must be an object (got {})".format(_describe(normalize)))
        kind = check.get(normalize, "kind", "features.normalize.")
        if kind not in NORMALIZATIONS:
            raise check.fail("features.normalize.kind", "must be one of {} (got {})".format(
                ", ".join(NORMALIZATIONS), _describe(kind)))
        self.normalization = kind
        if kind == "none":
            return
        what = "observation names {} dimensions".format(self.obs_dim)
        self._shift = check.numbers(check.get(normalize, "shift", "features.normalize."), "features.normalize.shift",
                                    self.obs_dim, what)
        self._scale = check.numbers(check.get(normalize, "scale", "features.normalize."), "features.normalize.scale",
                                    self.obs_dim, what)
        for j, h in enumerate(self._scale):
            if not h > 0:
                raise check.fail("features.normalize.scale[{}]".format(j), "must be greater than 0 (got {!r})".format(h))

    def _init_family(self, check: _Checker, features: dict) -> None:
        """The matrix of a polynomial (exponents), Fourier (coefficients) or RBF (centres, widths) policy."""
        key = {"polynomial": "exponents", "fourier": "coefficients", "rbf": "centres"}[self.kind]
        rows = check.get(features, key, "features.")
        self._C = check.matrix(rows, "features." + key, check.row_count(rows, "features." + key), "", self.obs_dim,
                               "observation names {} dimensions".format(self.obs_dim))
        self.n_features = len(self._C)
        self._features_text = "features.{} has {} rows".format(key, self.n_features)
        if self.kind == "polynomial":
            for i, row in enumerate(self._C):
                for j, c in enumerate(row):
                    if not (c >= 0 and c == int(c)):
                        raise check.fail("features.exponents[{}][{}]".format(i, j),
                                         "must be a whole number >= 0 (got {!r})".format(c))
                    if c > MAX_POLYNOMIAL_EXPONENT:
                        raise check.fail("features.exponents[{}][{}]".format(i, j),
                                         "must be at most {} (got {!r}): each power is that many products, "
                                         "computed for every action".format(MAX_POLYNOMIAL_EXPONENT, c))
        if self.kind == "rbf":
            self._widths = check.numbers(check.get(features, "widths", "features."), "features.widths",
                                         self.obs_dim, "observation names {} dimensions".format(self.obs_dim))
            for j, sigma in enumerate(self._widths):
                if not sigma > 0:
                    raise check.fail("features.widths[{}]".format(j), "must be greater than 0 (got {!r})".format(sigma))

    def _grid_text(self) -> str:
        if self.kind != "bins":
            return ""
        return " ({} bins)".format(" x ".join(str(n) for n in self._bins))

    # ------------------------------------------------------------------ reading

    @classmethod
    def load(cls, path, max_bytes: int = MAX_POLICY_BYTES) -> "Policy":
        """Read a policy file written by ``tdlab export``; :class:`PolicyError` if it is bad.

        The file is untrusted: a file over ``max_bytes`` bytes is refused from
        its size before it is read (and at most ``max_bytes + 1`` bytes are ever
        read), it must be UTF-8 (a bad byte is reported with its offset), and its
        brackets may nest at most :data:`MAX_POLICY_DEPTH` deep (checked before
        the JSON parser runs).  Memory stays within a few times the file's size:
        long tables of numbers (``q_table``, ``weights``, ``features.W`` …) are
        parsed a slice at a time into flat arrays of floats (8 bytes a number),
        and the rest of the file may hold at most :data:`MAX_POLICY_ITEMS` values
        plus one per 16 bytes (checked before it is parsed).
        """
        source = str(path)
        try:
            with open(path, "rb") as handle:
                try:
                    size = os.fstat(handle.fileno()).st_size
                except OSError:
                    size = 0
                if size > max_bytes:
                    raise PolicyError("{}: larger than {} bytes, the limit for a policy file (Policy.load(path, "
                                      "max_bytes=...) reads a larger one)".format(source, max_bytes))
                # read(n) allocates n bytes first: ask for what the file holds (one more tells it grew)
                wanted = max_bytes + 1 if size <= 0 else min(max_bytes, size) + 1
                raw = handle.read(wanted)
                if len(raw) == wanted and wanted <= max_bytes:  # it grew while being read
                    raw += handle.read(max_bytes + 1 - wanted)
        except OSError as exc:
            raise PolicyError("{}: cannot read the policy file ({})".format(source, exc.strerror or exc)) from None
        if len(raw) > max_bytes:  # a file that grew, or one without a size (a pipe)
            raise PolicyError("{}: larger than {} bytes, the limit for a policy file (Policy.load(path, "
                              "max_bytes=...) reads a larger one)".format(source, max_bytes))
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise PolicyError("{}: not valid UTF-8 at byte {} ({}); a policy file is JSON text".format(
                source, exc.start, exc.reason)) from None
        size, raw = len(raw), None
        if json_depth_exceeds(text, MAX_POLICY_DEPTH):
            raise PolicyError("{}: not a policy file: JSON nested deeper than {} levels".format(source, MAX_POLICY_DEPTH))
        token = "tdlab-table-" + os.urandom(16).hex()
        skeleton, tables = _compact_tables(text, token)
        items, allowed = json_items_bound(skeleton), MAX_POLICY_ITEMS + size // 16
        if items > allowed:
            raise PolicyError("{}: not a policy file: about {} JSON values outside its tables, more than the {} a "
                              "file of {} bytes may hold".format(source, items, allowed, size))

        def table_of(mapping: dict):
            if len(mapping) == 1 and token in mapping and isinstance(mapping[token], int):
                return tables[mapping[token]]
            return mapping

        try:
            data = json.loads(skeleton, object_hook=table_of if tables else None)
        except (ValueError, RecursionError) as exc:  # json.JSONDecodeError, or an over-long integer
            raise PolicyError("{}: not valid JSON ({})".format(source, _shorten(str(exc)))) from None
        del skeleton
        return cls(data, source)

    @classmethod
    def from_dict(cls, data: dict, source: str = "policy") -> "Policy":
        """A policy from an already parsed mapping (what ``json.load`` of a policy file gives)."""
        return cls(data, source)

    # ------------------------------------------------------------------ names

    @property
    def action_names(self) -> list:
        """One name per action, in index order (``act`` returns an index into this list)."""
        return list(self._action_names)

    @property
    def bins(self) -> list:
        """Bins per observation dimension (``bins`` policies; an empty list otherwise)."""
        return list(self._bins) if self.kind == "bins" else []

    @property
    def observation_names(self) -> list:
        """One name per observation dimension, in order."""
        return list(self._observation_names)

    # ------------------------------------------------------------------ acting

    def _values(self, observation) -> list:
        """Check ``observation`` and convert it to a list of finite floats."""
        try:
            n = len(observation)
        except TypeError:
            raise ObservationError("observation: expected a sequence of {} numbers ({}), got {}".format(
                self.obs_dim, ", ".join(self._observation_names), _describe(observation))) from None
        if isinstance(observation, (str, bytes)) or n != self.obs_dim:
            raise ObservationError("observation: expected {} values ({}), got {}".format(
                self.obs_dim, ", ".join(self._observation_names),
                _describe(observation) if isinstance(observation, (str, bytes)) else n))
        values = []
        for j, value in enumerate(observation):
            name = self._observation_names[j]
            if isinstance(value, (str, bytes, bool)) or value is None:
                raise ObservationError("observation[{}] ({}): not a number (got {})".format(j, name, _describe(value)))
            try:
                x = float(value)
            except (TypeError, ValueError, OverflowError):
                raise ObservationError("observation[{}] ({}): not a number (got {})".format(
                    j, name, _describe(value))) from None
            if not math.isfinite(x):
                raise ObservationError("observation[{}] ({}): must be finite (got {})".format(j, name, x))
            values.append(x)
        return values

    def state_index(self, observation) -> int:
        """The row of the Q-table for ``observation`` (tabular policies only)."""
        if not self.tabular:
            raise TypeError("state_index: a linear ({}) policy has no table".format(self.kind))
        if self.kind == "discrete":
            return self._discrete_state(observation)
        obs = self._values(observation)
        bins, low, high = self._bins, self._low, self._high
        index = 0
        for j in range(len(bins)):
            # Exactly tdlab.features.bins.bin_index: the same operations in the same order.
            n = bins[j]
            k = 0
            if obs[j] > low[j]:
                scaled = (obs[j] - low[j]) * n / (high[j] - low[j])
                k = n - 1 if scaled >= n else int(scaled)
            index = index * n + k
        return index

    def _discrete_state(self, observation) -> int:
        value = observation
        if not isinstance(value, (str, bytes)):
            try:
                if len(value) == 1:
                    value = value[0]
            except TypeError:
                pass
        try:
            if isinstance(value, bool):
                raise TypeError
            state = operator.index(value)
        except TypeError:
            raise ObservationError("observation: expected a state index (an integer 0 ... {}), got {}".format(
                self.n_states - 1, _describe(observation))) from None
        if not 0 <= state < self.n_states:
            raise ObservationError("observation: state {} is out of range (0 ... {})".format(state, self.n_states - 1))
        return state

    def features(self, observation) -> list:
        """The features ``x(s)`` of ``observation`` (linear policies; tiles: how often each tile is active)."""
        if self.tabular:
            raise TypeError("features: a tabular ({}) policy has no dense features".format(self.kind))
        if self.kind == "tiles":
            x = [0.0] * self.iht_size
            for i in self.active_tiles(observation):
                if i >= 0:
                    x[i] += 1.0
            return x
        obs = self._scaled(self._values(observation))
        if self.kind == "polynomial":
            x = [_product(c_i, obs) for c_i in self._C]
        elif self.kind == "fourier":
            # cos(π c_iᵀ u), u_j = (s̃_j + 1) / 2, summed in dimension order as tdlab sums it.
            u = [(s + 1.0) * 0.5 for s in obs]
            x = [math.cos(math.pi * _dot(c_i, u, 0.0)) for c_i in self._C]
        elif self.kind == "rbf":
            x = [math.exp(-0.5 * _squared_distance(c_i, obs, self._widths)) for c_i in self._C]
        else:
            activate = self._activate
            x = []
            for W_i, b_i in zip(self._W, self._b):
                z = _dot(W_i, obs, b_i)  # b first, then the dimensions in index order, as tdlab sums them
                x.append(activate(z) if math.isfinite(z) else math.nan)
            if self._unit_scale != 1.0:
                x = [v * self._unit_scale for v in x]
        for i, value in enumerate(x):
            if not math.isfinite(value):
                raise ObservationError("observation: too large for the features (unit {} overflows; got {})".format(
                    i, obs))
        return x

    def _scaled(self, obs: list) -> list:
        """The observation after ``features.normalize`` (the same operations as tdlab.features.normalize.apply)."""
        if self.tabular or self.normalization == "none":
            return obs
        scaled = [(v - m) / h for v, m, h in zip(obs, self._shift, self._scale)]
        if self.normalization == "bounds":
            scaled = [min(max(v, -1.0), 1.0) for v in scaled]
        return scaled

    @property
    def feature_summary(self) -> str:
        """What the dense features are, e.g. ``random cos units`` or ``fourier features`` (linear policies)."""
        if self.kind == "random_units":
            return "random {} units".format(self.activation)
        if self.kind == "tiles":
            return "tile-coded features ({} tilings, {} tiles stored)".format(self.tilings, len(self._table))
        return "{} features".format(self.kind)

    def q_values(self, observation) -> list:
        """``q(s, a)`` for every action ``a`` at ``observation``, a new list of floats."""
        if self.tabular:
            return list(self._q_table[self.state_index(observation)])
        if self.kind == "tiles":
            active = self.active_tiles(observation)
            q = []
            for w_a in self._weights:
                total = 0.0
                for i in active:  # in tiling order, plain additions: tdlab's sparse_linear.value
                    if i >= 0:
                        total += w_a[i]
                q.append(total)
            return q
        x = self.features(observation)
        return [math.fsum(map(operator.mul, w_a, x)) for w_a in self._weights]

    def act(self, observation) -> int:
        """Index of the greedy action at ``observation`` (the lowest index among equal values)."""
        q = self.q_values(observation)
        best, best_value = 0, q[0]
        for a in range(1, len(q)):
            if q[a] > best_value:
                best, best_value = a, q[a]
        return best

    def __repr__(self) -> str:
        size = ("{} states".format(self.n_states) if self.tabular
                else "{} {}".format(self.n_features, self.feature_summary))
        return "<Policy {} agent {} of {!r} on {}: {}, {} actions>".format(
            self.kind, self.agent, self.study, self.env_id, size, self.n_actions)


USAGE = """usage: python runtime.py POLICY.json V1 V2 ...
       python runtime.py drive POLICY.json --robot ROBOT [--config ROBOT.json] [--steps N] [--rate HZ] [--log F]

  POLICY.json V1 V2 ...   print the greedy action's index and name for the observation V1 V2 ...
  drive                   drive a robot with the policy (the device/ folder beside this file; ROBOT is
                          serial:PORT[@BAUD] or i2c:BUS[:ADDRESS]; sim needs tdlab installed);
                          python runtime.py drive --help lists every option and exit status"""


def drive(argv) -> int:
    """``python runtime.py drive POLICY.json --robot ROBOT ...``: drive a robot (the ``device`` package beside this file).

    The drive loop lives in ``tdlab/device/`` (standard library only, like this
    file); on a robot, copy that folder next to ``runtime.py`` as ``device/``.
    """
    if __package__:  # tdlab.runtime
        from tdlab.device.drive import main as drive_main
    else:
        import os

        here = os.path.dirname(os.path.abspath(__file__))
        if here not in sys.path:  # python -I (isolated) does not put the script's folder on the path
            sys.path.insert(0, here)
        try:
            from device.drive import main as drive_main
        except ImportError as exc:
            print("error: the drive loop needs the device/ folder beside runtime.py ({})".format(exc),
                  file=sys.stderr)
            return 2
    return drive_main(argv, load_policy=Policy.load)


def main(argv=None) -> int:
    """``python runtime.py POLICY.json V1 V2 ...``: print the greedy action's index and name.

    ``python runtime.py drive POLICY.json --robot ROBOT ...`` drives a robot instead (see :func:`drive`).
    """
    args = sys.argv[1:] if argv is None else list(argv)
    if args and args[0] == "drive":
        return drive(args[1:])
    if not args or args[0] in ("-h", "--help"):
        print(USAGE, file=sys.stdout if args else sys.stderr)
        return 0 if args else 2
    try:
        policy = Policy.load(args[0])
        if policy.kind == "discrete":
            try:
                observation = [int(v) for v in args[1:]]
            except ValueError:
                raise ObservationError("observation: expected a state index, got {}".format(" ".join(args[1:])))
        else:
            try:
                observation = [float(v) for v in args[1:]]
            except ValueError:
                raise ObservationError("observation: expected numbers, got {}".format(" ".join(args[1:])))
        action = policy.act(observation)
    except (PolicyError, ObservationError) as exc:
        print("error: {}".format(exc), file=sys.stderr)
        return 2
    print("{}\t{}".format(action, policy.action_names[action]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
