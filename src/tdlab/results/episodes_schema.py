"""The Arrow schema of ``episodes.parquet``, fixed from the study before any row is written.

``episodes.parquet`` is written slice by slice (:mod:`tdlab.results.episodes_file`):
one or more row groups per slice of agents, each slice holding the rows of only
some configurations.  So no column's type may be inferred from the rows of a
slice: a slice whose configurations all leave a key column empty (the cases
that do not set ``env.id``) would infer it as ``null``, and the next slice's
text would not fit.  The rule, the same for every row group:

- the fixed columns have fixed types: ``agent``, ``config``, ``seed``,
  ``episode``, ``length``, ``trained_episodes`` int64; ``return``,
  ``discounted_return``, ``epsilon`` float64; ``phase`` a dictionary of text
  (its categories: ``train``, ``test``, and ``eval`` with evaluation);
- an environment statistic is float64 (``success`` bool);
- a key column (``case`` and each key the grid or the cases vary) takes its
  type from the readable values of *every* configuration
  (:func:`tdlab.results.tables.column_values`): all bool → bool; all int →
  int64; ints and floats → float64; anything else → text.  A configuration
  that leaves the key unset holds a null there; a key no configuration sets
  is of type null throughout.

These are the types ``DataFrame.to_parquet`` inferred from a whole table, so a
folder reads back as it did (``pandas.read_parquet``: an int column with
nulls as float64 with NaN, a bool column with nulls as object, text as
``str``).
"""

from __future__ import annotations

import numbers

import numpy as np
import pandas as pd
import pyarrow as pa

from tdlab.experiment.study import Configuration

#: The fixed columns of every episodes table, with their Arrow types, in the table's order.
FIXED_FIELDS = [("agent", pa.int64()), ("config", pa.int64()), ("seed", pa.int64()), ("phase", None),
                ("episode", pa.int64()), ("return", pa.float64()), ("discounted_return", pa.float64()),
                ("length", pa.int64()), ("epsilon", pa.float64())]
PHASE_TYPE = pa.dictionary(pa.int8(), pa.string())


def _kind(value) -> str:
    """``bool``, ``int``, ``float`` or ``text``: what a key's value stores as (NumPy scalars as their Python kind)."""
    if isinstance(value, (bool, np.bool_)):
        return "bool"
    if isinstance(value, numbers.Integral):
        return "int"
    if isinstance(value, numbers.Real):
        return "float"
    return "text"


def value_type(values) -> pa.DataType:
    """The Arrow type of a key column from its values in every configuration (None: the key is unset there)."""
    kinds = {_kind(v) for v in values if v is not None}
    if not kinds:
        return pa.null()
    if kinds == {"bool"}:
        return pa.bool_()
    if kinds == {"int"}:
        return pa.int64()
    if kinds <= {"int", "float"}:
        return pa.float64()
    return pa.string()


def episodes_schema(configurations: list[Configuration], stat_names: list[str], with_eval: bool,
                    key_values: dict[str, dict[int, object]], with_case: bool) -> pa.Schema:
    """The schema of ``episodes.parquet`` for these configurations (see the module's rule).

    ``key_values`` maps each key column to the readable value of every
    configuration (:func:`tdlab.results.tables.column_values`).
    """
    fields = [pa.field(name, PHASE_TYPE if name == "phase" else kind) for name, kind in FIXED_FIELDS]
    if with_eval:
        fields.append(pa.field("trained_episodes", pa.int64()))
    fields += [pa.field(name, pa.bool_() if name == "success" else pa.float64()) for name in stat_names]
    if with_case:
        fields.append(pa.field("case", value_type([c.case for c in configurations])))
    fields += [pa.field(key, value_type(list(values.values()))) for key, values in key_values.items()]
    return pa.schema(fields)


def column_array(values: pd.Series, kind: pa.DataType) -> pa.Array:
    """One column of a frame as an Arrow array of type ``kind`` (None and NaN become nulls)."""
    if pa.types.is_null(kind):
        return pa.nulls(len(values))
    if pa.types.is_dictionary(kind):
        return pa.array(values, type=kind)
    try:
        return pa.array(values, type=kind, from_pandas=True)
    except (pa.ArrowInvalid, pa.ArrowTypeError):
        if not pa.types.is_string(kind):
            raise
    # A text column whose values are not all text (a date from YAML, text mixed with numbers): as text.
    return pa.array([None if pd.isna(v) else str(v) for v in values], type=kind)


def frame_table(frame: pd.DataFrame, schema: pa.Schema) -> pa.Table:
    """A part of the episodes table as an Arrow table of exactly ``schema`` (its columns, order and types)."""
    missing = [name for name in schema.names if name not in frame.columns]
    if missing:
        raise ValueError(f"the episodes part lacks the columns {missing}")
    arrays = [column_array(frame[f.name], f.type) for f in schema]
    return pa.Table.from_arrays(arrays, schema=schema)


def with_pandas_metadata(schema: pa.Schema, frame: pd.DataFrame) -> pa.Schema:
    """``schema`` carrying the pandas metadata of ``frame`` (a table of the same columns): how pandas reads it back."""
    metadata = pa.Schema.from_pandas(frame, preserve_index=False).metadata
    return schema.with_metadata(metadata)
