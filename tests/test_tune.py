"""`tdlab tune`: Optuna's trials run in batches as one population each; the folder; resume; refusals."""

from __future__ import annotations

import json
import math
import sqlite3
from pathlib import Path

import pandas as pd
import pytest
import yaml
from typer.testing import CliRunner

import tdlab
from tdlab.cli import app
from tdlab.errors import UserError
from tdlab.tune import folder as files
from tdlab.tune.results import TuneResults, _safe_storage

runner = CliRunner()


def cliff_study(**changes) -> dict:
    """A small CliffWalking study whose α, ε and rule really change the return (a search worth running)."""
    study = {
        "name": "tune-cliff",
        "env": {"id": "CliffWalking-v1", "max_episode_steps": 150},
        "features": {"kind": "discrete"},
        "learner": {"kind": "tabular", "rule": "sarsa", "alpha": 0.5, "gamma": 1.0},
        "exploration": {"epsilon": 0.1},
        "episodes": 40,
        "seeds": 3,
        "seed": 0,
        "test_episodes": 1,
        "search": {
            "learner.alpha": {"low": 0.05, "high": 1.0, "log": True},
            "exploration.epsilon": {"low": 0.0, "high": 0.3, "step": 0.05},
            "learner.rule": {"choices": ["sarsa", "q_learning"]},
        },
    }
    study.update(changes)
    return study


def cartpole_study() -> dict:
    """Tabular Q-learning on binned CartPole, 60 episodes: greedy returns that differ between trials early on."""
    from tdlab.experiment.study import read_study

    study = read_study("cartpole-exploration")
    for key in ("cases", "snapshots", "plots", "description"):
        study.pop(key)
    return {**study, "name": "tune-cartpole", "episodes": 60, "seeds": 3, "test_episodes": 0,
            "search": {"learner.alpha": {"low": 0.01, "high": 1.0, "log": True},
                       "exploration.epsilon": {"low": 0.0, "high": 0.5}}}


def write(path: Path, study: dict) -> Path:
    path.write_text(yaml.safe_dump(study, sort_keys=False))
    return path


def tune_cli(*args: str):
    return runner.invoke(app, ["tune", *map(str, args)], env={"COLUMNS": "200"})


@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    """One tuning of 7 trials, 3 per batch, through the command line."""
    base = tmp_path_factory.mktemp("tune")
    study = write(base / "study.yaml", cliff_study())
    out = base / "out"
    result = tune_cli(study, "--trials", 7, "--batch", 3, "--out", out, "--seed", 3)
    assert result.exit_code == 0, result.output
    return study, out, result.output


def test_a_tuning_writes_its_folder_with_every_trial_and_the_best(tuned):
    _, out, output = tuned
    assert sorted(p.name for p in out.iterdir()) == ["best.yaml", "optuna.db", "plots", "trials.csv", "tune.json"]
    trials = pd.read_csv(out / files.TRIALS_FILE)
    assert list(trials["number"]) == list(range(7)) and set(trials["state"]) == {"COMPLETE"}
    assert list(trials["batch"]) == [0, 0, 0, 1, 1, 1, 2]  # batches of 3, the last one short
    # Each trial's value is its row of the batch's summary: the objective column, over the study's 3 seeds.
    assert (trials["value"] == trials["summary.final_return_mean"]).all()
    assert (trials["summary.seeds"] == 3).all()
    run = json.loads((out / files.TUNE_FILE).read_text())
    assert run["signature"] == files.SIGNATURE and run["state"] == "finished" and run["finished_trials"] == 7
    best = trials.loc[trials["value"].idxmax()]
    assert run["best"]["number"] == best["number"] and run["best"]["value"] == best["value"]
    assert run["best"]["params"]["learner.alpha"] == best["params.learner.alpha"]
    assert [b["trials"] for b in run["batches"]] == [[0, 1, 2], [3, 4, 5], [6]]
    assert run["agent_steps"] == sum(b["agent_steps"] for b in run["batches"]) > 0
    assert f"best: trial {best['number']}" in " ".join(output.split())
    assert sorted(p.name for p in (out / "plots").iterdir()) == [
        "objective_vs_params.png", "optimization_history.png", "param_importances.png"]
    # The storage is Optuna's own: the same trials, read by Optuna.
    import optuna

    stored = optuna.load_study(study_name="tune-cliff", storage=f"sqlite:///{out / files.STORAGE_FILE}")
    assert [t.value for t in stored.trials] == list(trials["value"])


def test_the_best_study_file_reruns_the_best_trial_exactly(tuned, tmp_path):
    _, out, _ = tuned
    run = json.loads((out / files.TUNE_FILE).read_text())
    best = yaml.safe_load((out / files.BEST_FILE).read_text())
    assert "search" not in best
    assert best["learner"]["alpha"] == run["best"]["params"]["learner.alpha"]
    results = tdlab.run(str(out / files.BEST_FILE), plots=False)
    assert results.summary["final_return_mean"].iloc[0] == run["best"]["value"]  # same seeds: the same number


def test_the_same_seed_draws_the_same_trials_and_results(tuned, tmp_path):
    study, out, _ = tuned
    again = tdlab.tune(str(study), trials=3, batch=3, out=tmp_path / "again", seed=3, plots=False)
    first_batch = pd.read_csv(out / files.TRIALS_FILE).iloc[:3]
    pd.testing.assert_frame_equal(pd.read_csv(again.folder / files.TRIALS_FILE), first_batch, check_dtype=False)
    other = tdlab.tune(str(study), trials=3, batch=3, out=tmp_path / "other", seed=4, plots=False)
    assert not other.trials["params.learner.alpha"].equals(first_batch["params.learner.alpha"])


def test_resume_continues_to_more_trials_and_keeps_the_earlier_ones(tuned, tmp_path):
    study, out, _ = tuned
    copy = tmp_path / "copy"
    import shutil

    shutil.copytree(out, copy)
    before = pd.read_csv(copy / files.TRIALS_FILE)
    result = tune_cli(study, "--trials", 9, "--batch", 3, "--out", copy, "--seed", 3, "--resume")
    assert result.exit_code == 0, result.output
    after = pd.read_csv(copy / files.TRIALS_FILE)
    assert len(after) == 9 and list(after["batch"])[7:] == [3, 3]
    pd.testing.assert_frame_equal(after.iloc[:7].reset_index(drop=True), before, check_dtype=False)
    # Without --resume the folder is refused, and nothing in it changes.
    snapshot = {p.name: p.read_bytes() for p in copy.iterdir() if p.is_file()}
    refused = tune_cli(study, "--trials", 9, "--out", copy)
    assert refused.exit_code == 2 and "--resume" in refused.output
    assert {p.name: p.read_bytes() for p in copy.iterdir() if p.is_file()} == snapshot


def test_an_interrupted_batch_is_left_out_of_the_storage_and_resume_runs_it(tmp_path):
    study = cliff_study(episodes=10)
    out = tmp_path / "out"
    batch = [None]

    def interrupt_in_the_second_batch(done: int, steps: int) -> None:
        if batch[0] == 1 and steps > 0:  # Ctrl-C once the second batch has simulated something
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        tdlab.tune(study, trials=6, batch=3, out=out, seed=1, progress=interrupt_in_the_second_batch,
                   on_batch=lambda index, *_: batch.__setitem__(0, index), plots=False)
    kept = json.loads((out / files.TUNE_FILE).read_text())
    assert kept["state"] == "running" and kept["finished_trials"] == 3  # the first batch is in the folder
    first = pd.read_csv(out / files.TRIALS_FILE)
    import optuna

    stored = optuna.load_study(study_name="tune-cliff", storage=f"sqlite:///{out / files.STORAGE_FILE}")
    assert [t.state.name for t in stored.trials] == ["COMPLETE"] * 3  # the interrupted batch left nothing
    results = tdlab.tune(study, trials=6, batch=3, out=out, seed=1, resume=True, plots=False)
    trials = pd.read_csv(out / files.TRIALS_FILE)
    assert results.run["finished_trials"] == 6 and list(trials["state"]) == ["COMPLETE"] * 6
    assert list(trials["batch"]) == [0, 0, 0, 1, 1, 1]
    pd.testing.assert_frame_equal(trials.iloc[:3], first, check_dtype=False)


def test_the_grid_sampler_runs_every_grid_point_once(tmp_path):
    study = cliff_study(search={"learner.alpha": {"choices": [0.1, 0.5]},
                                "exploration.epsilon": {"low": 0.0, "high": 0.2, "step": 0.1}}, episodes=10)
    results = tdlab.tune(study, trials=50, batch=4, out=tmp_path / "grid", sampler="grid", plots=False)
    points = {(row["params.learner.alpha"], round(row["params.exploration.epsilon"], 9))
              for _, row in results.trials.iterrows()}
    assert len(results.trials) == 6 and points == {(a, e) for a in (0.1, 0.5) for e in (0.0, 0.1, 0.2)}


def test_trials_that_diverge_fail_saying_why_and_a_robust_objective_scores_the_rest(tmp_path):
    study = cliff_study(search={"learner.q_init": {"choices": [0.0, 1e308]}}, episodes=5)
    study["learner"]["alpha"] = 1.0
    results = tdlab.tune(study, trials=2, batch=2, out=tmp_path / "t", sampler="grid",
                         objective="final_return_iqm", plots=False)
    by_init = {row["params.learner.q_init"]: row for _, row in results.trials.iterrows()}
    assert by_init[0.0]["state"] == "COMPLETE" and by_init[0.0]["value"] == by_init[0.0]["summary.final_return_iqm"]
    if by_init[1e308]["state"] == "FAIL":  # every seed diverged (an infinite TD error)
        assert "diverged" in by_init[1e308]["why"]
    assert results.best_params == {"learner.q_init": 0.0}


def test_a_storage_url_of_the_users_keeps_the_trials_there(tmp_path):
    db = tmp_path / "shared.db"
    results = tdlab.tune(cliff_study(episodes=10), trials=2, batch=2, out=tmp_path / "t", storage=f"sqlite:///{db}",
                         plots=False)
    assert not (tmp_path / "t" / files.STORAGE_FILE).exists()
    assert results.run["storage"] == f"sqlite:///{db}"
    with sqlite3.connect(db) as connection:
        assert connection.execute("select count(*) from trials").fetchone()[0] == 2
    # A second tuning of the same study into that storage must say --resume.
    with pytest.raises(UserError, match="--resume"):
        tdlab.tune(cliff_study(episodes=10), trials=2, out=tmp_path / "u", storage=f"sqlite:///{db}")
    assert not (tmp_path / "u").exists()


def test_a_storage_password_is_not_written_to_tune_json():
    assert _safe_storage("postgresql://me:secret@db.example:5432/optuna") == "postgresql://me:***@db.example:5432/optuna"
    assert _safe_storage("sqlite:////tmp/x.db") == "sqlite:////tmp/x.db"


def test_the_results_reload_and_show_as_html_with_names_escaped(tuned):
    _, out, _ = tuned
    loaded = TuneResults.load(out)
    assert loaded.best_params == json.loads((out / files.TUNE_FILE).read_text())["best"]["params"]
    assert len(loaded.trials) == 7 and loaded.best_config["name"] == "tune-cliff"
    html = loaded._repr_html_()
    assert "tune-cliff" in html and "<table" in html and "data:image/png;base64," in html
    loaded.run["study"] = "<script>x</script>"
    assert "<script>" not in loaded._repr_html_()


BAD = [
    ({"search": None}, [], "search: the study has no search section"),
    ({"search": {"learner.alhpa": {"low": 0.1, "high": 0.5}}}, [], "learner.alhpa"),
    ({"search": {"learner.alpha": {"low": 0.5, "high": 0.1}}}, [], "search.learner.alpha: low (0.5) must be below"),
    ({"search": {"learner.alpha": {"low": 0.0, "high": 0.5, "log": True}}}, [], "search.learner.alpha.low"),
    ({"search": {"exploration.epsilon": {"low": 0.0, "high": 2.0}}}, [], "exploration.epsilon"),
    ({"search": {"learner.alpha": {"low": 0.1, "high": 0.5, "stpe": 0.1}}}, [], "search.learner.alpha.stpe"),
    ({"search": {"seeds": {"low": 1, "high": 5, "int": True}}}, [], "search.seeds: cannot be searched"),
    ({"search": {"learner.rule": {"choices": []}}}, [], "search.learner.rule.choices"),
    ({"grid": {"learner.gamma": [0.9, 1.0]}}, [], "grid: a study to tune has no grid"),
    ({}, ["--sampler", "grid"], "search.learner.alpha: the grid sampler needs choices or a step"),
    ({}, ["--objective", "final_reward"], "--objective: 'final_reward'"),
    ({"test_episodes": 0}, ["--objective", "test_return_mean"], "no test episodes"),
    ({}, ["--sampler", "bayes"], "--sampler: must be one of"),
    ({}, ["--trials", "0"], "--trials: must be a whole number"),
    ({}, ["--direction", "up"], "--direction"),
    ({}, ["--resume"], "--resume:"),
]


@pytest.mark.parametrize("changes, args, message", BAD, ids=[m[:40] for _, _, m in BAD])
def test_bad_input_is_refused_with_one_message_and_nothing_written(tmp_path, changes, args, message):
    study = cliff_study(**changes)
    if study.get("search") is None:
        study.pop("search")
    path = write(tmp_path / "study.yaml", study)
    out = tmp_path / "out"
    arguments = ["--trials", "4", *args] if "--trials" not in args else args
    result = tune_cli(path, *arguments, "--out", out)
    assert result.exit_code == 2, result.output
    text = " ".join(result.output.split())
    assert message in text and "Traceback" not in text
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["study.yaml"]


def test_a_folder_holding_the_users_files_is_refused_and_left_alone(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    result = tune_cli(write(tmp_path / "s.yaml", cliff_study()), "--trials", 2, "--out", out)
    assert result.exit_code == 2 and "not empty" in result.output
    assert [p.name for p in out.iterdir()] == ["notes.txt"]


def test_tdlab_run_says_a_search_section_is_for_tdlab_tune(tmp_path):
    result = runner.invoke(app, ["run", str(write(tmp_path / "s.yaml", cliff_study())), "--out", str(tmp_path / "r")])
    assert result.exit_code == 2 and "search: read by `tdlab tune` only" in " ".join(result.output.split())


def test_math_of_grid_points_matches_the_step():
    from tdlab.tune.space import parse_search

    (p,) = parse_search({"x.y": {"low": 0.0, "high": 0.3, "step": 0.1}})
    assert p.grid() == [0.0, 0.1, 0.2, 0.3] and all(math.isfinite(v) for v in p.grid())
    (q,) = parse_search({"a.b": {"low": 2, "high": 10, "step": 4, "int": True}})
    assert q.grid() == [2, 6, 10]


def test_tdlab_report_of_a_tuning_folder_shows_trials_figures_and_the_best(tuned, tmp_path):
    from html.parser import HTMLParser

    _, out, _ = tuned
    page = tmp_path / "tuned.html"
    result = runner.invoke(app, ["report", str(out), "--out", str(page)])
    assert result.exit_code == 0, result.output
    html = page.read_text()

    class Parser(HTMLParser):
        images, rows, text = [], 0, []

        def handle_starttag(self, tag, attrs):
            attrs = dict(attrs)
            if tag == "img":
                self.images.append(attrs["src"])
            if tag == "tr":
                Parser.rows += 1

        def handle_data(self, data):
            self.text.append(data)

    parser = Parser()
    parser.feed(html)
    assert len(parser.images) == 3 and all(src.startswith("data:image/png;base64,") for src in parser.images)
    assert parser.rows == 7 + 2  # every trial, under a two-row header (the parameters' group)
    text = " ".join(" ".join(parser.text).split())
    run = json.loads((out / files.TUNE_FILE).read_text())
    assert f"Best: trial {run['best']['number']}" in text and "Optimisation history" in text
    assert (out / files.BEST_FILE).read_text().splitlines()[2] in text  # best.yaml is shown
    assert "default-src &#39;none&#39;" in html  # the run report's policy (escaped in its attribute): nothing loads
    # A tuning folder's report is a page of its own.
    mixed = runner.invoke(app, ["report", str(out), str(out), "--out", str(tmp_path / "x.html")])
    assert mixed.exit_code == 2 and not (tmp_path / "x.html").exists()


def test_a_tuning_on_ray_stores_the_trials_of_the_local_one(ray_instance, tmp_path):
    study = cliff_study(episodes=10)
    local = tdlab.tune(study, trials=4, batch=2, out=tmp_path / "local", seed=5, plots=False)
    on_ray = tdlab.tune(study, trials=4, batch=2, out=tmp_path / "ray", seed=5, executor="ray", plots=False)
    pd.testing.assert_frame_equal(pd.read_csv(tmp_path / "ray" / files.TRIALS_FILE),
                                  pd.read_csv(tmp_path / "local" / files.TRIALS_FILE))
    assert on_ray.best_params == local.best_params


def test_pruned_trials_stop_in_the_same_run_and_leave_the_others_unchanged(tmp_path):
    """Random draws (the same with and without pruning): pruned trials' agents stop early; the rest are unchanged."""
    study = {**cartpole_study(), "evaluation": {"every": 10, "episodes": 2}}
    plain = tdlab.tune(study, trials=12, batch=3, out=tmp_path / "plain", sampler="random", seed=2, plots=False)
    pruned = tdlab.tune(study, trials=12, batch=3, out=tmp_path / "pruned", sampler="random", seed=2,
                        pruner="median", plots=False)
    a, b = plain.trials, pruned.trials
    params = [c for c in a.columns if c.startswith("params.")]
    pd.testing.assert_frame_equal(a[params], b[params])  # the same draws
    stopped = b[b["state"] == "PRUNED"]
    assert len(stopped) >= 1 and (b.loc[b["batch"] < 2, "state"] == "COMPLETE").all()  # 5 complete trials first
    assert (stopped["pruned_at"] < 60).all() and stopped["summary.final_return_mean"].isna().all()
    kept = b["state"] == "COMPLETE"
    assert (a.loc[kept, "value"] == b.loc[kept, "value"]).all()  # a trial's numbers do not depend on the others
    steps = {run: [batch["agent_steps"] for batch in r.run["batches"]] for run, r in (("a", plain), ("b", pruned))}
    assert sum(steps["b"]) < sum(steps["a"]) and steps["b"][:2] == steps["a"][:2]
    import optuna

    stored = optuna.load_study(study_name="tune-cartpole",
                               storage=f"sqlite:///{tmp_path / 'pruned' / files.STORAGE_FILE}")
    for trial in stored.trials:
        assert sorted(trial.intermediate_values) == list(range(10, 10 * len(trial.intermediate_values) + 1, 10))
        if trial.state.name == "PRUNED":
            assert max(trial.intermediate_values) == trial.user_attrs["pruned_at"]


def test_pruning_needs_evaluation_rows_and_the_local_executor(tmp_path):
    with pytest.raises(UserError, match="evaluation"):
        tdlab.tune(cliff_study(), trials=2, out=tmp_path / "a", pruner="median")
    with pytest.raises(UserError, match="--executor local"):
        tdlab.tune(cliff_study(evaluation={"every": 10, "episodes": 1}), trials=2, out=tmp_path / "b",
                   pruner="median", executor="ray")
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


WITHOUT_TUNE_EXTRA = """
import sys

class TuneExtraNotInstalled:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("optuna", "cmaes"):
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None

sys.meta_path.insert(0, TuneExtraNotInstalled())
import tdlab.cli
sys.argv = ["tdlab"] + sys.argv[1:]
tdlab.cli.main()
"""


def test_without_the_tune_extra_the_command_names_it_in_one_line_and_writes_nothing(tmp_path):
    import subprocess
    import sys

    study = write(tmp_path / "study.yaml", cliff_study())
    done = subprocess.run([sys.executable, "-c", WITHOUT_TUNE_EXTRA, "tune", str(study), "--trials", "2", "--out",
                           str(tmp_path / "out")], capture_output=True, text=True, timeout=120,
                          env={**__import__("os").environ, "COLUMNS": "300"})
    assert done.returncode == 2, done.stderr[-1000:]
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "pip install 'tdlab[tune]'" in lines[0] and "Traceback" not in done.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["study.yaml"]


def test_progress_true_shows_one_bar_for_the_whole_tuning(tmp_path, capfd):
    tdlab.tune(cliff_study(episodes=10), trials=4, batch=2, out=tmp_path / "t", plots=False, progress=True)
    shown = " ".join(capfd.readouterr().err.split())
    agent_episodes = 10 + 1  # training and test episodes of each of a trial's 3 agents
    assert f"{4 * 3 * agent_episodes}/{4 * 3 * agent_episodes} episodes" in shown and "tuned" in shown
