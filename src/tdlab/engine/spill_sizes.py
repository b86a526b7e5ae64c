"""How many episode rows the record stream holds in memory (:mod:`tdlab.engine.spill` uses them).

Apart from the spill itself (numpy, pyarrow) so that the run's estimate
(:mod:`tdlab.experiment.budget`) counts them before the engine is imported.
"""

#: Rows of a slice: the most ``episodes.parquet`` holds in memory while it is written.
SLICE_ROWS = 1 << 18
#: Rows buffered before they are written as row groups.
BUFFER_ROWS = 1 << 17
