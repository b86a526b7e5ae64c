"""Property tests (Hypothesis) of the streamed ``episodes.parquet`` writer: key columns some configurations leave empty.

Configurations set a text, a float, an int, a bool and a mixed-number key
column — or leave it unset — at random; their agents' rows go through a real
:class:`~tdlab.engine.records.EpisodeLog` and spill cut into slices of one or
two agents, so a key column is all null in some row groups and set in
others.  The file must be written with one schema, hold the nulls where a
configuration has no value, and read back as ``DataFrame.to_parquet`` of the
whole table in memory reads back (the file as written before records streamed).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
from hypothesis import given
from hypothesis import strategies as st

from tdlab.engine import build_agents, configuration_spaces
from tdlab.engine.records import EpisodeLog
from tdlab.experiment.study import expand
from tdlab.results.episodes_file import EpisodeRows

from test_properties_cli import SCALARS  # noqa: F401

CHAIN = {"name": "chain", "env": {"id": "tdlab/Chain-v0", "n_states": 4, "max_episode_steps": 3},
         "learner": {"kind": "tabular", "alpha": 0.1, "gamma": 0.9}, "exploration": {"epsilon": 0.2},
         "episodes": 5, "seeds": 1, "test_episodes": 2, "seed": 3}

#: Key column → (strategy of its values, the Arrow type the file must give it).
KEYS = {
    "env.label": (st.text(max_size=8), pa.string()),
    "learner.alpha": (st.floats(-1e6, 1e6, allow_nan=False), pa.float64()),
    "env.max_episode_steps": (st.integers(-(2 ** 40), 2 ** 40), pa.int64()),
    "env.flag": (st.booleans(), pa.bool_()),
    "learner.gamma": (st.one_of(st.integers(-5, 5), st.floats(0, 1)), None),  # float64 unless only ints drawn
}


@st.composite
def designs(draw):
    """(per configuration: its case label or None and its key values, seeds per configuration, agents per slice)."""
    n_configs = draw(st.integers(3, 5))  # with slices of two agents, still two row groups or more
    configs = []
    for _ in range(n_configs):
        values = {key: draw(values) for key, (values, _) in KEYS.items() if draw(st.booleans())}
        configs.append((draw(st.one_of(st.none(), st.text(min_size=1, max_size=6))), values))
    return configs, draw(st.integers(1, 2)), draw(st.integers(1, 2))


def streamed_rows(configs, seeds: int, slice_agents: int) -> EpisodeRows:
    """The episode rows of agents of these configurations, streamed through a log with random returns."""
    _, (base,) = expand({**CHAIN, "seeds": seeds})
    agents, compiled = build_agents([base], "auto", [configuration_spaces(base.study)])
    configurations = [dataclasses.replace(base, index=j, label=f"c{j}", case=case, values=values)
                      for j, (case, values) in enumerate(configs)]
    population = [dataclasses.replace(agent, index=j * seeds + agent.seed_index, configuration=configuration)
                  for j, configuration in enumerate(configurations) for agent in agents]
    log = EpisodeLog.for_agents(population, compiled * len(configurations))
    log.plan.slice_agents = slice_agents
    n, width = len(population), base.study.engine_episodes
    returns = np.random.default_rng(len(population)).normal(size=(n, width))
    log.add_block(np.arange(n), 0, returns, returns * 0.5, np.full((n, width), 3), np.full((n, width), 0.2), {})
    return EpisodeRows(population, configurations, log)


def expected_type(key: str, values: list) -> pa.DataType:
    given_type = KEYS[key][1]
    if given_type is not None:
        return given_type
    return pa.int64() if all(type(v) is int for v in values) else pa.float64()


@given(designs())
def test_key_columns_left_empty_by_some_configurations_stream_in_row_groups_of_one_schema(tmp_path_factory, design):
    configs, seeds, slice_agents = design
    rows = streamed_rows(configs, seeds, slice_agents)
    path = tmp_path_factory.mktemp("episodes") / "episodes.parquet"
    n_rows = rows.write(path)

    handle = pq.ParquetFile(path)
    n_agents = len(configs) * seeds
    assert handle.metadata.num_rows == n_rows == n_agents * 7  # 5 training and 2 test episodes each
    assert handle.metadata.num_row_groups == -(-n_agents // slice_agents) > 1  # a row group per slice
    schema = handle.schema_arrow
    set_keys = {key for _, values in configs for key in values}
    for key in set_keys:  # each key's type comes from every configuration, whichever slice holds it
        assert schema.field(key).type == expected_type(key, [v[key] for _, v in configs if key in v]), key
    if any(case is not None for case, _ in configs):
        assert schema.field("case").type == pa.string()

    # Every row group: nulls exactly for the agents whose configuration leaves the key unset.
    for group in range(handle.metadata.num_row_groups):
        table = handle.read_row_group(group)
        assert table.schema.remove_metadata() == schema.remove_metadata()
        config_of = table.column("config").to_numpy()
        for key in set_keys:
            unset = np.array([key not in configs[c][1] for c in config_of])
            assert np.array_equal(table.column(key).is_null().to_numpy(zero_copy_only=False), unset), (group, key)

    # Read back as the whole table written at once by pandas reads back (the file before streaming).
    got = pd.read_parquet(path)
    whole = tmp_path_factory.mktemp("whole") / "episodes.parquet"
    rows.to_frame().to_parquet(whole, index=False)
    pd.testing.assert_frame_equal(got, pd.read_parquet(whole), check_exact=True)
    for key in set_keys:
        values = [v.get(key) for _, v in configs]
        column = got[key]
        if schema.field(key).type == pa.string():
            assert column.dtype == "str"
        elif schema.field(key).type == pa.bool_():
            assert column.dtype == (object if None in values else bool)
        elif schema.field(key).type == pa.int64():
            assert column.dtype == (np.float64 if None in values else np.int64)
        else:
            assert column.dtype == np.float64
        by_config = got.groupby("config")[key].first()
        for c, value in enumerate(values):
            assert (pd.isna(by_config[c]) if value is None else by_config[c] == value), (key, c)
