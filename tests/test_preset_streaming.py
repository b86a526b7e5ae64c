"""Every preset, run at a size whose ``episodes.parquet`` streams in more than one row group, writes its folder.

A full-size run streams its records in slices of agents (``SLICE_ROWS`` rows
each); a reduced-size run fits in one, so it never met a slice that holds
only configurations leaving a key column empty (``mountaincar-shaping``'s
``env.id``: the save failed after minutes of simulation).  Here the slice is
made one agent small, so each preset's folder has a row group per agent; the
file must read back as the whole table written at once reads back, with the
types of the study's columns and nulls exactly where a configuration leaves
a key unset.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

import tdlab
from tdlab.engine import spill as spill_module
from tdlab.experiment.study import apply_overrides, expand, preset_descriptions, read_study
from tdlab.results.tables import column_values

#: Tiny runs: one seed (two for a preset of one configuration), three training and one test episode.
SMALL = {"episodes": 3, "test_episodes": 1}
#: What a preset needs besides to run that small.
EXTRA = {"sb-mountain-car-tiles-cost-to-go": {"snapshots": [0, "end"]}}
FIXED_DTYPES = {"agent": np.int64, "config": np.int64, "seed": np.int64, "episode": np.int64, "return": np.float64,
                "discounted_return": np.float64, "length": np.int64, "epsilon": np.float64}


def configurations_of(preset: str, overrides: dict) -> list:
    """The preset's configurations with these overrides (expanded only: no environment is built)."""
    return expand(apply_overrides(read_study(preset), overrides, []))[1]


def small_set(preset: str) -> dict:
    overrides = {**SMALL, **EXTRA.get(preset, {})}
    return {**overrides, "seeds": 1 if len(configurations_of(preset, overrides)) > 1 else 2}


@pytest.mark.parametrize("preset", sorted(preset_descriptions()))
def test_each_preset_streams_its_episodes_in_several_row_groups_and_reads_them_back(preset, tmp_path, monkeypatch):
    overrides = small_set(preset)
    whole = tdlab.run(preset, set=overrides).episodes  # the table in memory, from one slice
    monkeypatch.setattr(spill_module, "SLICE_ROWS", 1)  # a slice (and a row group) per agent
    out = tmp_path / "run"
    tdlab.run(preset, set=overrides, out=out, plots=False)

    path = out / "episodes.parquet"
    metadata = pq.ParquetFile(path).metadata
    assert metadata.num_row_groups > 1 and metadata.num_rows == len(whole)
    got = pd.read_parquet(path)
    reference = tmp_path / "whole.parquet"
    whole.to_parquet(reference, index=False)  # how the file was written before records streamed
    pd.testing.assert_frame_equal(got, pd.read_parquet(reference), check_exact=True)
    pd.testing.assert_frame_equal(tdlab.Results.load(out, episodes="lazy").episodes, got, check_exact=True)

    for name, dtype in FIXED_DTYPES.items():
        assert got[name].dtype == dtype, name
    assert isinstance(got["phase"].dtype, pd.CategoricalDtype)
    configurations = configurations_of(preset, overrides)
    for key, values in column_values(configurations).items():
        unset = got["config"].map(lambda c: values[c] is None).to_numpy(dtype=bool)
        assert np.array_equal(got[key].isna().to_numpy(), unset), key  # nulls exactly where a key is unset
        if not unset.all():
            assert got[key].dtype in (np.int64, np.float64, bool, object, "str"), (key, got[key].dtype)
