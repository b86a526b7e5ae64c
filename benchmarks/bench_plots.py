"""CPU seconds of ``tdlab plot DIR``: the whole redraw and each figure in it (issue 21, point 5).

Usage (from the repository root, with the project venv)::

    .venv/bin/python benchmarks/bench_plots.py RUN_FOLDER [--repeat 3]

The run folder is redrawn into a temporary copy of its ``plots/`` (the folder
itself is not touched): every figure of :func:`tdlab.plots.plot_results` is
timed on its own (``time.process_time``, CPU seconds of this process, which on
a shared machine are steadier than wall time), and so are reading the folder
and the whole call.  The best of ``--repeat`` runs is reported per figure.

There is no plain reference to compare with here (a figure is a figure); the
target is the issue's: ``tdlab plot`` of the full Study 1 run folder
(36 configurations × 10 seeds) in at most 5 CPU-seconds, start-up included.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run", type=Path, help="a run folder written by `tdlab run`")
    parser.add_argument("--repeat", type=int, default=3, help="redraws (the best CPU time per figure is reported)")
    args = parser.parse_args()

    started = time.process_time()
    import tdlab.plots as plots
    from tdlab.results.results import Results

    imported = time.process_time() - started
    per_figure: dict[str, list[float]] = {}
    original_draw = plots.Figures.draw

    def timed_draw(self, name, make):
        begin = time.process_time()
        try:
            original_draw(self, name, make)
        finally:
            per_figure.setdefault(name, []).append(time.process_time() - begin)

    plots.Figures.draw = timed_draw
    totals, loads = [], []
    with tempfile.TemporaryDirectory(prefix="bench-plots-") as scratch:
        for _ in range(args.repeat):
            begin = time.process_time()
            results = Results.load(args.run, episodes="lazy")
            loaded = time.process_time()
            figures = plots.plot_results(results, Path(scratch) / "plots")
            totals.append(time.process_time() - begin)
            loads.append(loaded - begin)
            shutil.rmtree(Path(scratch) / "plots")
    print(f"run folder: {args.run}  ({results.run.get('configurations', '?')} configurations, "
          f"{results.run.get('agents', '?')} agents; machine: {(results.run.get('machine') or {}).get('processor')})")
    print(f"import tdlab.plots (matplotlib, pandas): {imported:6.2f} CPU s (once per process)")
    print(f"read the run folder:                     {min(loads):6.2f} CPU s")
    for name, seconds in per_figure.items():
        print(f"  {name:<32} {min(seconds):6.2f} CPU s   (runs: {', '.join(f'{s:.2f}' for s in seconds)})")
    print(f"plot_results, all {len(figures)} files:          {min(totals):6.2f} CPU s (best of {args.repeat})")
    if figures.skipped:
        print("skipped: " + "; ".join(f"{k}: {v}" for k, v in figures.skipped.items()))


if __name__ == "__main__":
    main()
