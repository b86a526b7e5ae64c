"""Divergence is detected, stops the agent and is reported, never drawn as a curve."""

import numpy as np

import tdlab
from tdlab.plots.learning_curves import plot_learning_curves

from conftest import tiny_linear_study


def test_a_huge_step_size_diverges_and_is_reported(tmp_path):
    results = tdlab.run(tiny_linear_study(grid={"learner.alpha": [0.001, 50.0]}, episodes=60))
    agents = results.agents
    bad = agents[agents["learner.alpha"] == 50.0]
    good = agents[agents["learner.alpha"] == 0.001]
    assert bad["diverged_episode"].notna().all()
    assert good["diverged_episode"].isna().all()
    summary = results.summary.set_index("learner.alpha")
    assert summary.loc[50.0, "diverged"] == 3 and summary.loc[0.001, "diverged"] == 0
    assert np.isnan(summary.loc[50.0, "final_return_mean"])
    # No episode row after (or at) the divergence episode, and every logged return is finite.
    episodes = results.episodes
    for _, agent in bad.iterrows():
        rows = episodes[episodes["agent"] == agent["agent"]]
        assert (rows["episode"] < agent["diverged_episode"]).all()
        assert (rows["phase"] == "train").all()
    assert np.isfinite(episodes["return"]).all()
    # The figure says so in its legend instead of drawing a line.
    import matplotlib.pyplot as plt

    captured = {}
    original = plt.Figure.savefig

    def spy(fig, *args, **kwargs):
        captured["labels"] = [t.get_text() for ax in fig.axes for t in ax.get_legend().get_texts()]
        captured["lines"] = [len(line.get_xdata()) for ax in fig.axes for line in ax.get_lines()]
        return original(fig, *args, **kwargs)

    plt.Figure.savefig = spy
    try:
        plot_learning_curves(results.episodes, results.agents, tmp_path / "c.png")
    finally:
        plt.Figure.savefig = original
    assert any("3/3 seeds diverged" in label for label in captured["labels"])
    assert sorted(captured["lines"]) == [0, 60 if 60 <= 300 else 300]
