"""Figures laid out once: the bands' numpy bootstrap, the window figure's geometry, modified runs' titles."""

from __future__ import annotations

import json

import numpy as np
import pytest

import tdlab
from tdlab.plots import learning_curves, windowed
from tdlab.results import bootstrap as bands
from tdlab.plots.titles import changes, run_title
from tdlab.results.stats import bootstrap_ci
from conftest import tiny_linear_study


@pytest.mark.parametrize("shape", [(2, 5), (3, 7), (10, 300), (37, 20)])
def test_band_is_bootstrap_ci_up_to_rounding(shape):
    samples = np.random.default_rng(shape[0]).normal(size=shape)
    samples[:, 0] = 1.5  # identical seeds: the interval collapses onto the mean
    low, high = bands.band(samples)
    want_low, want_high = bootstrap_ci(samples)
    np.testing.assert_allclose(low, want_low, rtol=0, atol=1e-12)
    np.testing.assert_allclose(high, want_high, rtol=0, atol=1e-12)
    assert low[0] == high[0] == 1.5


def test_band_of_one_seed_is_its_value():
    low, high = bands.band(np.array([[1.0, 2.0, 3.0]]))
    assert low.tolist() == high.tolist() == [1.0, 2.0, 3.0]


@pytest.mark.parametrize("quantiles", [(0.025, 0.975), (0.975, 0.025), (0.0, 1.0), (0.5,), (0.3, 0.7), (0.9, 0.1, 0.5)])
@pytest.mark.parametrize("layout", ["rows", "columns", "overwrite"])
def test_linear_quantiles_are_numpys(quantiles, layout):
    """Each quantile is numpy's, whatever the order asked, the memory layout, or in place (one partition per quantile)."""
    values = np.random.default_rng(3).normal(size=(40, 2000))
    values[:, :300] = np.round(values[:, :300], 1)  # ties
    if layout == "columns":
        values = np.asfortranarray(values)
    want = np.quantile(values, quantiles, axis=-1)
    kept = values.copy()
    got = bands.linear_quantiles(values, quantiles, overwrite=layout == "overwrite")
    for g, w in zip(got, want):
        assert np.array_equal(g, w)
    if layout != "overwrite":
        assert np.array_equal(values, kept)  # a copy was partitioned, not the caller's array
    else:
        assert np.array_equal(np.sort(values, axis=-1), np.sort(kept, axis=-1))  # reordered, the same values


def test_band_bounds_are_the_quantiles_of_the_resample_means():
    """The resample means' new layout and selection give the bounds of the plain formula (quantiles of the einsum)."""
    from tdlab.results.stats import CONFIDENCE

    samples = np.random.default_rng(5).normal(size=(10, 300))
    counts = bands.resample_counts(10).astype(float)
    means = np.einsum("sp,rs->pr", samples, counts) / 10
    alpha = (1 - CONFIDENCE) / 2
    want_low, want_high = np.quantile(means, (alpha, 1 - alpha), axis=-1)
    low, high = bands.band(samples)
    assert np.array_equal(low, want_low) and np.array_equal(high, want_high)


@pytest.mark.parametrize("limits", [(0, 1000), (-120, 120), (8.3, 500.2), (-0.07, 0.07), (3, 3.0001), (-1e6, -2)])
def test_panel_ticks_are_maxnlocators_inside_the_range(limits):
    """InsideLocator makes only the ticks matplotlib would draw: MaxNLocator's, less those beyond the range."""
    from matplotlib.ticker import MaxNLocator

    from tdlab.plots.layout import PANEL_TICKS, inside_locator
    from tdlab.plots.style import subplots

    fig, ax = subplots()
    ax.set_xlim(*limits)
    ax.xaxis.set_major_locator(inside_locator())
    everything = MaxNLocator(nbins=PANEL_TICKS, steps=[1, 2, 2.5, 5, 10]).tick_values(*limits)
    low, high = limits
    assert ax.get_xticks().tolist() == [t for t in everything if low <= t <= high]
    if limits == (-120, 120):  # MaxNLocator reaches out to ±200; those two ticks are not made
        assert everything.tolist() == [-200, -100, 0, 100, 200] and ax.get_xticks().tolist() == [-100, 0, 100]
    fig.canvas.draw()
    drawn = [tick.get_loc() for tick in ax.xaxis.get_major_ticks() if tick.get_visible()]
    assert drawn == ax.get_xticks().tolist()


def test_windows_are_steps_across_their_span():
    import pandas as pd

    table = pd.DataFrame({"episode": [0, 1, 2, 3, 4], "return": [1.0, 3.0, 5.0, 7.0, 9.0]})
    x, y = windowed.steps(windowed.window_stats(table, 2), 2, 5)
    assert x.tolist() == [0, 2, 2, 4, 4, 5]  # the last, shorter window ends at the last episode
    assert y["mean"].tolist() == [2.0, 2.0, 6.0, 6.0, 9.0, 9.0]


def test_titles_name_what_a_run_changed():
    run = {"overrides": {"learner.alpha": 0.01, "seeds": 3, "grid": {"learner.alpha": list(range(40))}}}
    assert changes(run)[:2] == ["seeds=3", "learner.alpha=0.01"]
    assert changes(run)[2].endswith("…") and len(changes(run)[2]) <= len("grid=") + 40
    assert run_title({"name": "s"}, run).startswith("s (modified: seeds=3, learner.alpha=0.01, grid=")
    assert run_title({"name": "s"}, {"overrides": {}}) == run_title({"name": "s"}, {}) == "s"


@pytest.fixture(scope="module")
def modified_run(tmp_path_factory):
    """A tiny run changed with seeds=, episodes= and set=, and every figure it drew (captured before saving)."""
    out = tmp_path_factory.mktemp("modified") / "run"
    drawn = {}
    patch = pytest.MonkeyPatch()
    for module in (windowed, learning_curves):
        original = module.save

        def capture(fig, path, original=original):
            fig.canvas.draw()
            fig.tdlab_test_renderer = fig.canvas.get_renderer()  # saving closes the figure's canvas
            drawn[path.name] = fig
            return original(fig, path)

        patch.setattr(module, "save", capture)
    try:
        tdlab.run(tiny_linear_study(plots={"window": 2}), seeds=2, episodes=5, set={"learner.gamma": 0.9}, out=out)
    finally:
        patch.undo()
    return out, drawn


def _texts(fig) -> str:
    return " ".join(t.get_text() for t in fig.texts) + " ".join(ax.get_title() for ax in fig.axes)


def test_run_json_keeps_the_overrides_and_every_figure_says_them(modified_run):
    out, drawn = modified_run
    assert json.loads((out / "run.json").read_text())["overrides"] == {"seeds": 2, "episodes": 5,
                                                                       "learner.gamma": 0.9}
    assert {"learning_curves.png", "final_returns.png", "windowed_returns.png"} <= set(drawn)
    for name, fig in drawn.items():
        assert "tiny (modified: seeds=2, episodes=5, learner.gamma=0.9)" in _texts(fig), name


def test_report_page_is_titled_with_the_changes(modified_run, tmp_path):
    out, _ = modified_run
    html = tdlab.report(out, out=tmp_path / "r.html").read_text()
    assert "<title>tiny (modified: seeds=2, episodes=5, learner.gamma=0.9)</title>" in html
    assert "this run changed the study: seeds=2, episodes=5, learner.gamma=0.9" in html


def test_window_figure_title_and_legend_clear_of_the_panels_and_axis_to_the_last_episode(modified_run):
    _, drawn = modified_run
    fig = drawn["windowed_returns.png"]
    renderer = fig.tdlab_test_renderer
    panels = [ax.get_window_extent(renderer) for ax in fig.axes if ax.get_visible()]
    title = [t for t in fig.texts if "return per window" in t.get_text()][0].get_window_extent(renderer)
    assert fig.legends and not any(ax.get_legend() for ax in fig.axes)  # one legend, outside every panel
    legend = fig.legends[0].get_window_extent(renderer)
    headings = [ax.title.get_window_extent(renderer) for ax in fig.axes if ax.get_visible()]
    for box in panels + headings:
        assert not box.overlaps(title) and not box.overlaps(legend)
    assert not title.overlaps(legend)
    for ax in fig.axes:
        mean = ax.get_lines()[0]
        assert mean.get_xdata().max() == 5  # five episodes in windows of 2: the last window ends at 5
        assert ax.get_xlim()[1] >= 5


def test_drawing_the_figures_leaves_pyplot_to_the_user(tmp_path):
    """tdlab's figures are its own: pyplot's backend (Jupyter's inline one) and its open figures stay the user's."""
    import subprocess
    import sys

    script = (
        "import matplotlib, matplotlib.pyplot as plt, tdlab\n"
        "from tdlab.plots import plot_results\n"
        "mine = plt.figure()\n"
        "before = matplotlib.get_backend()\n"
        f"results = tdlab.run({tiny_linear_study(episodes=4, seeds=1)!r}, plots=False)\n"
        f"figures = plot_results(results, {str(tmp_path)!r})\n"
        "assert figures, 'no figure drawn'\n"
        "assert matplotlib.get_backend() == before, (before, matplotlib.get_backend())\n"
        "assert plt.get_fignums() == [mine.number], plt.get_fignums()\n"
        "print('ok', before)\n"
    )
    # The backend a user chose (here the template backend, which any matplotlib has) stays chosen.
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                            env={**__import__("os").environ, "MPLBACKEND": "template"})
    assert result.returncode == 0, result.stderr[-2000:]
    assert "ok template" in result.stdout
