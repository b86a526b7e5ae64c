"""Episode records that stream: a bounded sink, record.every, row groups, the summary over every episode."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

import tdlab
from tdlab.engine import build_agents, configuration_spaces
from tdlab.engine import spill as spill_module
from tdlab.engine.accumulators import StreamingMean, program
from tdlab.engine.records import EpisodeLog
from tdlab.experiment.study import expand, read_study

from run_folders import interrupt_after

CHAIN = {
    "name": "chain", "env": {"id": "tdlab/Chain-v0", "n_states": 4, "max_episode_steps": 3},
    "learner": {"kind": "tabular", "alpha": 0.1, "gamma": 0.9}, "exploration": {"epsilon": 0.2},
    "episodes": 40, "seeds": 3, "test_episodes": 4, "seed": 3,
}


def robot_study(**changes) -> dict:
    """The robot preset, small: a success statistic, evaluation rounds, test episodes, a grid."""
    return {**read_study("robot-sweep-alpha"), "episodes": 24, "seeds": 2, "test_episodes": 3,
            "evaluation": {"every": 8, "episodes": 2}, **changes}


def log_for(raw: dict) -> tuple[EpisodeLog, list]:
    _, configurations = expand(raw)
    spaces = [configuration_spaces(c.study) for c in configurations]
    agents, compiled = build_agents(configurations, "auto", spaces)
    return EpisodeLog.for_agents(agents, compiled), agents


def state_bytes(log: EpisodeLog) -> int:
    """Bytes of every array the log holds itself (not its spill on disk)."""
    return sum(getattr(log, f.name).nbytes for f in dataclasses.fields(log)
               if isinstance(getattr(log, f.name), np.ndarray))


# ------------------------------------------------------------------------- the sink's memory
@pytest.mark.parametrize("episodes", [1_000, 50_000])
def test_the_log_holds_a_bounded_number_of_rows_whatever_the_number_of_episodes(episodes):
    log, agents = log_for({**CHAIN, "episodes": episodes, "seeds": 20})
    n = len(agents)
    baseline = state_bytes(log)
    rng = np.random.default_rng(0)
    width = 500
    largest_pending = 0
    for start in range(0, episodes, width):
        block = rng.normal(size=(n, width))
        log.add_block(np.arange(n), start, block, block, np.full((n, width), 3), np.full((n, width), 0.1), {})
        largest_pending = max(largest_pending, log.spill._pending_rows)
    assert state_bytes(log) == baseline  # per-agent arrays only: no column per episode
    assert largest_pending < spill_module.BUFFER_ROWS  # at most one buffer of rows waits in memory
    assert log.spill.rows_written + log.spill._pending_rows == n * episodes


def test_the_streaming_mean_is_pandas_groupby_mean_to_the_bit():
    rng = np.random.default_rng(1)
    for n in [1, 2, 7, 8, 9, 16, 17, 127, 128, 129, 130, 136, 257, 1000, 2001, 9000]:
        values = rng.choice([-200.0, -3.3, -1.0, 0.1, 1e3], size=(4, n)) * rng.uniform(0.5, 2.0, size=(4, n))
        mean = StreamingMean.empty(4)
        for position in range(n):
            mean.add(np.arange(4), position, n, values[:, position])
        table = pd.DataFrame({"agent": np.repeat(np.arange(4), n), "return": values.ravel()})
        expected = table.groupby("agent")["return"].mean().to_numpy()
        assert np.array_equal(mean.means(np.full(4, n)), expected), n
        assert program(n).lengths.sum() == n


def test_a_streaming_mean_with_missing_values_is_nan():
    mean = StreamingMean.empty(2)
    for position in range(5):
        mean.add(np.array([0]) if position == 4 else np.arange(2), position, 5, np.full(1 if position == 4 else 2, 1.5))
    got = mean.means(np.array([5, 5]))
    assert got[0] == 1.5 and np.isnan(got[1])


# ------------------------------------------------------------------------- record.every
def test_record_every_keeps_every_kth_training_episode_and_every_other_one():
    every = 5
    full = tdlab.run(robot_study())
    thin = tdlab.run(robot_study(record={"every": every}))
    e, f = thin.episodes, full.episodes
    train = e[e["phase"] == "train"]
    assert sorted(set(train["episode"])) == list(range(every - 1, 24, every))  # 4, 9, 14, 19
    for phase in ("eval", "test"):
        pd.testing.assert_frame_equal(e[e["phase"] == phase].reset_index(drop=True),
                                      f[f["phase"] == phase].reset_index(drop=True))
    kept = f[(f["phase"] != "train") | (f["episode"] % every == every - 1)].reset_index(drop=True)
    pd.testing.assert_frame_equal(e.reset_index(drop=True), kept)
    # The summary is over every episode, whatever is recorded: the same to the bit.
    pd.testing.assert_frame_equal(thin.summary, full.summary, check_exact=True)
    assert "train_success_rate" in thin.summary.columns


def test_record_every_is_refused_below_one():
    from tdlab.api import prepare

    with pytest.raises(tdlab.UserError, match="record.every"):
        prepare({**CHAIN, "record": {"every": 0}})


# ------------------------------------------------------------------------- the written file
def test_episodes_parquet_is_written_in_row_groups_with_the_same_rows(tmp_path, monkeypatch):
    one = tdlab.run(CHAIN, out=tmp_path / "one", plots=False)
    reference = pd.read_parquet(tmp_path / "one" / "episodes.parquet")
    monkeypatch.setattr(spill_module, "SLICE_ROWS", 60)  # about one agent per slice
    monkeypatch.setattr(spill_module, "BUFFER_ROWS", 16)
    tdlab.run(CHAIN, out=tmp_path / "sliced", plots=False)
    meta = pq.ParquetFile(tmp_path / "sliced" / "episodes.parquet").metadata
    assert meta.num_row_groups >= 3 and meta.num_rows == len(reference)
    sliced = pd.read_parquet(tmp_path / "sliced" / "episodes.parquet")
    pd.testing.assert_frame_equal(sliced, reference, check_exact=True)
    assert list(pd.read_csv(tmp_path / "sliced" / "summary.csv").columns) == list(one.summary.columns)
    pd.testing.assert_frame_equal(pd.read_csv(tmp_path / "sliced" / "summary.csv"),
                                  pd.read_csv(tmp_path / "one" / "summary.csv"), check_exact=True)


def test_the_python_path_hands_over_blocks_and_gives_the_same_rows(monkeypatch):
    from tdlab.engine import python_runner

    study = {**CHAIN, "episodes": 12, "seeds": 2}
    whole = tdlab.run(study, engine="python")
    monkeypatch.setattr(python_runner, "BLOCK_EPISODES", 5)
    calls = []
    original = EpisodeLog.add_block

    def counting(self, rows, first_episode, returns, *args, **kwargs):
        calls.append((int(rows[0]), first_episode, returns.shape[1]))
        return original(self, rows, first_episode, returns, *args, **kwargs)

    monkeypatch.setattr(EpisodeLog, "add_block", counting)
    blocks = tdlab.run(study, engine="python")
    assert (0, 0, 5) in calls and (0, 5, 5) in calls and (0, 10, 5) in calls and (0, 15, 1) in calls
    pd.testing.assert_frame_equal(blocks.episodes, whole.episodes, check_exact=True)
    pd.testing.assert_frame_equal(blocks.summary, whole.summary, check_exact=True)


def test_the_compiled_runner_hands_over_each_chunk(monkeypatch):
    calls = []
    original = EpisodeLog.add_block

    def counting(self, rows, first_episode, returns, *args, **kwargs):
        calls.append((first_episode, returns.shape))
        return original(self, rows, first_episode, returns, *args, **kwargs)

    monkeypatch.setattr(EpisodeLog, "add_block", counting)
    tdlab.run({**CHAIN, "episodes": 200})
    starts = [start for start, _ in calls]
    assert starts == sorted(starts) and starts[0] == 0 and len(calls) > 10
    assert all(shape[0] == 3 and shape[1] <= 5 for _, shape in calls)  # 204 episodes in 50 chunks
    assert sum(shape[1] for _, shape in calls) == 204


# ------------------------------------------------------------------------- reading lazily
def test_results_read_lazily_and_the_figures_read_only_some_columns(tmp_path, monkeypatch):
    from tdlab.results import results as results_module

    monkeypatch.setattr(results_module, "EAGER_ROWS", 10)  # a "large" run: its table is never read whole
    out = tmp_path / "run"
    made = tdlab.run({**CHAIN, "episodes": 30}, out=out)
    assert not made.episodes_loaded  # written slice by slice from the records, never held whole
    results = tdlab.Results.load(out, episodes="lazy")
    assert not results.episodes_loaded
    n_columns = len(pq.read_schema(out / "episodes.parquet").names)
    asked = []
    original = pd.read_parquet

    def reading(path, *args, columns=None, filters=None, **kwargs):
        asked.append((columns, filters))
        return original(path, *args, columns=columns, filters=filters, **kwargs)

    monkeypatch.setattr(pd, "read_parquet", reading)
    from tdlab.plots import plot_run

    figures = plot_run(out)
    assert any(p.name == "learning_curves.png" for p in figures)
    assert not results.episodes_loaded
    assert asked and all(columns is not None for columns, _ in asked)  # never every column
    assert all(len(columns) < n_columns for columns, _ in asked)
    assert any(filters for _, filters in asked)  # rows filtered by phase in the file
    loaded = tdlab.Results.load(out, episodes="lazy")
    monkeypatch.setattr(pd, "read_parquet", original)
    pd.testing.assert_frame_equal(loaded.episodes, made.episodes)
    assert loaded.episodes_loaded


def test_results_load_reads_a_small_file_at_once_and_a_large_one_lazily(tmp_path, monkeypatch):
    from tdlab.results import results as results_module

    out = tmp_path / "run"
    tdlab.run(CHAIN, out=out, plots=False)
    assert tdlab.Results.load(out).episodes_loaded
    monkeypatch.setattr(results_module, "EAGER_ROWS", 10)
    lazy = tdlab.Results.load(out)
    assert not lazy.episodes_loaded
    rows = lazy.episode_rows(["agent", "return"], phase="test")
    assert list(rows.columns) == ["agent", "return"] and len(rows) == 3 * 4
    assert not lazy.episodes_loaded


# ------------------------------------------------------------------------- resume
def test_a_run_resumed_twice_keeps_its_records_beside_the_kept_work_and_ends_with_the_same_folder(
        tmp_path, monkeypatch):
    from run_folders import assert_same_run_folder

    from tdlab.results import rundir

    monkeypatch.setattr(spill_module, "SLICE_ROWS", 50)  # several slices, several row groups
    monkeypatch.setattr(spill_module, "BUFFER_ROWS", 32)
    study = {**robot_study(record={"every": 3}), "episodes": 60}
    tdlab.run(study, out=tmp_path / "reference")
    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        tdlab.run(study, out=out, checkpoint_every=0, progress=interrupt_after(20))
    first_parts = sorted(p.name for p in (out / rundir.KEPT_RECORDS_DIR).glob("part-*.parquet"))
    assert first_parts  # the checkpoints moved their closed parts beside the kept work
    with pytest.raises(KeyboardInterrupt):
        tdlab.run(study, out=out, resume=True, checkpoint_every=0, progress=interrupt_after(15))
    second_parts = sorted(p.name for p in (out / rundir.KEPT_RECORDS_DIR).glob("part-*.parquet"))
    assert second_parts and not set(first_parts) & set(second_parts)  # the first run's parts were copied, then removed
    results = tdlab.run(study, out=out, resume=True)
    assert results.run["executor"]["resumed"]["episodes"] > 0
    assert_same_run_folder(tmp_path / "reference", out)
    assert not (out / rundir.KEPT_RECORDS_DIR).exists()


def test_ray_shards_return_their_rows_and_the_driver_writes_the_local_folder(ray_instance, tmp_path, monkeypatch):
    """Each shard sends its agents' recorded rows back inline; the driver appends them as shards finish."""
    from run_folders import assert_same_run_folder

    monkeypatch.setattr(spill_module, "SLICE_ROWS", 40)  # the driver writes several slices
    study = robot_study(record={"every": 4}, seeds=3)
    tdlab.run(study, out=tmp_path / "local")
    results = tdlab.run(study, executor="ray", shards=3, out=tmp_path / "ray")
    assert len(results.run["executor"]["shards"]) == 3
    assert pq.ParquetFile(tmp_path / "ray" / "episodes.parquet").metadata.num_row_groups > 1
    assert_same_run_folder(tmp_path / "local", tmp_path / "ray")


def test_a_study_that_records_every_kth_episode_gets_its_figures_and_skips_the_arrival_count(tmp_path):
    out = tmp_path / "run"
    tdlab.run(robot_study(record={"every": 4}), out=out)
    drawn = {p.name for p in (out / "plots").glob("*.png")}
    assert {"learning_curves.png", "windowed_returns.png", "final_returns.png"} <= drawn
    skipped = (out / "plots" / "skipped.txt").read_text()
    assert "cumulative_successes.png" in skipped and "record.every" in skipped
    assert "cumulative_successes.png" not in drawn
