"""What is validated is what runs; a number is a number; every refusal is short and prints safely.

* Cross-key rules (``traces`` needs ``lambda``, …) hold for each configuration after its case
  and grid values are set, and a refusal names the configuration (issue 20, point 4).
* ``true`` and ``'100'`` are refused wherever the schema expects a number (point 7).
* Every refusal is one line of at most 300 characters; a study file that is not YAML (or a
  symlink to a file that is not) is quoted at most in a short excerpt; labels reach the
  terminal with their control characters escaped (point 7).
"""

from __future__ import annotations

import copy
import os

import pytest
import yaml
from typer.testing import CliRunner

from tdlab.api import prepare
from tdlab.cli import app
from tdlab.errors import UserError
from tdlab.excerpt import MAX_MESSAGE, printable
from tdlab.experiment.study import apply_overrides, expand, read_study

from conftest import tiny_linear_study

runner = CliRunner()

ESC = "\x1b"


def traces_study(**changes) -> dict:
    """The issue's example: replacing traces fixed, λ given by the grid (tabular SARSA(λ) on CliffWalking)."""
    study = {"name": "traces-from-the-grid", "env": {"id": "CliffWalking-v1", "max_episode_steps": 30},
             "learner": {"kind": "tabular", "rule": "sarsa", "alpha": 0.4, "gamma": 0.95, "traces": "replacing"},
             "exploration": {"epsilon": 0.2}, "episodes": 3, "seeds": 1,
             "grid": {"learner.lambda": [0.0, 0.9]}}
    study.update(copy.deepcopy(changes))
    return study


def refusal(raw: dict) -> str:
    with pytest.raises(UserError) as caught:
        expand(apply_overrides(raw, {}))
    message = str(caught.value)
    assert len(message) <= MAX_MESSAGE
    return message


def refused(args) -> str:
    result = runner.invoke(app, args)
    assert result.exit_code == 2, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit)
    assert "Traceback" not in result.output
    assert len(result.output.strip()) <= MAX_MESSAGE + len("error: ")
    return result.output


# ------------------------------------------------------------------ point 4: validate what runs
def test_a_key_the_grid_supplies_completes_a_fixed_key_that_needs_it(tmp_path):
    prepared = prepare(traces_study())
    assert [c.study.learner.lambda_ for c in prepared.configurations] == [0.0, 0.9]
    assert all(c.study.learner.traces == "replacing" for c in prepared.configurations)
    assert prepared.study.name == "traces-from-the-grid" and prepared.study.learner.lambda_ == 0.0
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(traces_study()))
    result = runner.invoke(app, ["run", str(tmp_path / "s.yaml"), "--out", str(tmp_path / "run"), "--no-plots"])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "run" / "summary.csv").is_file()
    assert yaml.safe_load((tmp_path / "run" / "config.yaml").read_text())["grid"] == {"learner.lambda": [0.0, 0.9]}


def test_a_case_may_supply_the_key_too_and_each_configuration_is_checked_alone():
    _, configurations = expand(traces_study(grid={}, cases=[{"label": "λ 0.5", "learner.lambda": 0.5},
                                                            {"learner.lambda": 0.8, "learner.rule": "q_learning"}]))
    assert [(c.label, c.study.learner.lambda_, c.study.learner.rule) for c in configurations] == [
        ("λ 0.5", 0.5, "sarsa"), ("lambda=0.8, rule=q_learning", 0.8, "q_learning")]


def test_a_grid_value_that_breaks_one_configuration_is_refused_naming_it():
    message = refusal(traces_study(learner={"kind": "tabular", "rule": "sarsa", "alpha": 0.4, "gamma": 0.95,
                                            "lambda": 0.9},
                                   grid={"learner.rule": ["sarsa", "expected_sarsa"]}))
    assert message.startswith("in configuration (learner.rule='expected_sarsa'): learner.lambda:"), message
    assert "not expected_sarsa" in message
    message = refusal(traces_study(grid={"learner.lambda": [0.9, None]}))
    assert message == ("in configuration (learner.lambda=None): learner.traces: replacing traces need "
                       "learner.lambda (λ in [0, 1])")


def test_a_case_that_breaks_a_rule_is_refused_by_its_label():
    message = refusal(traces_study(grid={}, cases=[{"label": "fine", "learner.lambda": 0.5},
                                                   {"label": "broken", "learner.alpha": 0.1}]))
    assert message.startswith("in configuration 'broken' (learner.alpha=0.1): learner.traces: replacing traces need")


def test_a_study_that_varies_nothing_is_still_refused_as_it_is():
    message = refusal(traces_study(grid={}))
    assert message == "learner.traces: replacing traces need learner.lambda (λ in [0, 1])"  # no "learner: " twice


def test_a_mistake_no_grid_or_case_touches_is_the_studys_own_and_named_as_such():
    assert refusal(traces_study(episodes=0)) == "episodes: Input should be greater than or equal to 1 (got 0)"
    assert refusal(traces_study(seeds=-1)).startswith("seeds: ")
    # … but the same key set by the grid is that configuration's.
    message = refusal(traces_study(grid={"learner.lambda": [0.5], "episodes": [2, 0]}))
    assert message.startswith("in configuration (learner.lambda=0.5, episodes=0): episodes: "), message


def test_a_base_value_the_grid_replaces_everywhere_is_not_checked_alone():
    study = tiny_linear_study()
    study["learner"]["alpha"] = "replaced by the grid"
    assert [c.study.learner.alpha for c in expand(study)[1]] == [0.001, 0.005]


def test_a_malformed_grid_is_still_refused_with_the_study_s_message():
    assert refusal(traces_study(grid={"learner.lambda": []})) == "grid.learner.lambda: needs at least one value"
    assert refusal(traces_study(grid={"learner.lambda": 0.5})).startswith("grid.learner.lambda: ")


# ------------------------------------------------------------------ point 7: a number is a number
FEATURES = {
    "random": {"kind": "random_units", "scales": [1.0], "units_per_scale": 4, "normalize": {"kind": "standardize",
                                                                                             "samples": 10}},
    "polynomial": {"kind": "polynomial", "order": 2, "normalize": {"kind": "bounds", "low": [0, 0, 0, 0],
                                                                   "high": [1, 1, 1, 1]}},
    "fourier": {"kind": "fourier", "order": 2, "normalize": {"kind": "bounds", "low": [0, 0, 0, 0],
                                                             "high": [1, 1, 1, 1]}},
    "rbf": {"kind": "rbf", "centres": 3, "width": 0.5, "normalize": {"kind": "bounds", "low": [0, 0, 0, 0],
                                                                    "high": [1, 1, 1, 1]}},
    "tiles": {"kind": "tiles", "tilings": 4, "tiles": 4, "iht_size": 64, "low": [0, 0, 0, 0], "high": [1, 1, 1, 1]},
    "bins": {"kind": "bins", "bins": [3, 3], "low": [0, 0], "high": [1, 1]},
}


def numeric_study(features: str = "random", **changes) -> dict:
    """A study where every numeric key the cases below set is valid as written."""
    tabular = features == "bins"
    study = tiny_linear_study(grid={}, features=copy.deepcopy(FEATURES[features]),
                              evaluation={"every": 5, "episodes": 2}, record={"every": 2}, snapshots=[3, "end"],
                              plots={"window": 10, "value_heatmap": {"x": 0, "y": 1},
                                     "steps_per_episode": {"episodes": 5},
                                     "learning_curves": {"y_range": [0, 100]}})
    if tabular:
        study["learner"] = {"kind": "tabular", "rule": "q_learning", "alpha": 0.1, "gamma": 0.9,
                            "q_init": {"kind": "uniform", "low": 0.0, "high": 1.0}}
    study.update(changes)
    return study


# (key, a valid value, the features of the study it is set in)
NUMERIC_KEYS = [
    ("episodes", 30, "random"), ("seeds", 2, "random"), ("seed", 1, "random"), ("test_episodes", 2, "random"),
    ("env.max_episode_steps", 50, "random"),
    ("features.units_per_scale", 4, "random"), ("features.scales", [1.0, 0.5], "random"),
    ("features.normalize.samples", 20, "random"),
    ("features.order", 2, "polynomial"), ("features.normalize.low", [0, 0, 0, 0], "polynomial"),
    ("features.order", 3, "fourier"),
    ("features.centres", 3, "rbf"), ("features.centres", [3, 3, 2, 2], "rbf"), ("features.width", 0.5, "rbf"),
    ("features.tilings", 4, "tiles"), ("features.tiles", 4, "tiles"), ("features.iht_size", 64, "tiles"),
    ("features.low", [0, 0, 0, 0], "tiles"),
    ("features.bins", [3, 3], "bins"), ("features.low", [0, 0], "bins"), ("features.high", [1, 1], "bins"),
    ("learner.q_init.low", 0.0, "bins"), ("learner.q_init.high", 1.0, "bins"),
    ("learner.alpha", {"kind": "visits", "power": 0.8}, "bins"),
    ("learner.alpha", 0.01, "random"), ("learner.gamma", 1, "random"),
    ("learner.alpha", {"kind": "decreasing", "value": 0.1, "n": 10}, "random"),
    ("learner.lambda", 0.5, "random"),
    ("exploration.epsilon", 0.1, "random"),
    ("exploration.epsilon", {"kind": "exponential", "init": 0.5, "factor": 0.9, "min": 0.01}, "random"),
    ("exploration.epsilon", {"kind": "glie", "b": 10}, "random"),
    ("exploration.epsilon", {"kind": "decreasing", "value": 0.5, "n": 10}, "random"),
    ("exploration.epsilon", {"kind": "constant", "value": 0.2}, "random"),
    ("evaluation.every", 5, "random"), ("evaluation.episodes", 2, "random"), ("record.every", 2, "random"),
    ("snapshots", [3, "end"], "random"),
    ("plots.window", 10, "random"), ("plots.value_heatmap.x", 0, "bins"), ("plots.value_heatmap.y", 1, "bins"),
    ("plots.steps_per_episode.episodes", 5, "random"), ("plots.learning_curves.y_range", [0, 100], "random"),
]


def _number_slots(key: str, value):
    """Every (dotted key, number) inside a valid value: the value itself, a list's entries, a schedule's numbers."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        yield key, value
    elif isinstance(value, list):
        for i, item in enumerate(value):
            yield from _number_slots(f"{key}.{i}", item)
    elif isinstance(value, dict):
        for name, item in value.items():
            yield from _number_slots(f"{key}.{name}", item)


def _with(study: dict, slot: str, value) -> dict:
    """A copy of ``study`` with the dotted ``slot`` (list indices too: ``features.scales.0``) set to ``value``."""
    study = copy.deepcopy(study)
    *path, last = slot.split(".")
    node = study
    for part in path:
        node = node[int(part)] if isinstance(node, list) else node[part]
    node[int(last) if isinstance(node, list) else last] = value
    return study


@pytest.mark.parametrize("key,valid,features", NUMERIC_KEYS, ids=[f"{k}-{f}" for k, _, f in NUMERIC_KEYS])
def test_a_boolean_or_a_string_where_a_number_is_expected_is_refused_naming_the_key(key, valid, features):
    study = apply_overrides(numeric_study(features), {key: valid})
    expand(study)  # valid as written: the refusals below are the values'
    for slot, number in _number_slots(key, valid):
        for bad, said in ((True, "the boolean true"), (False, "the boolean false"),
                          (str(number), f"the string '{number}'")):
            message = refusal(_with(study, slot, bad))
            assert message.startswith(f"{slot}: expected a number"), (slot, bad, message)
            assert said in message, (slot, bad, message)


@pytest.mark.parametrize("plots", [{"sweep": {"x": "learner.alpha", "first": True}},
                                   {"sweep": {"x": "learner.alpha", "last": "5"}},
                                   {"sweep": {"x": "learner.alpha", "first": 5, "y_range": [0, "1"]}}])
def test_the_sweep_hint_takes_numbers_only(plots):
    message = refusal(tiny_linear_study(plots=plots))
    assert message.startswith("plots.sweep.") and "expected a number" in message, message


def test_ints_are_numbers_where_a_float_is_expected_and_an_integer_field_wants_an_integer():
    _, (configuration,) = expand(numeric_study(grid={}, learner={"kind": "linear", "alpha": 1, "gamma": 1}))
    assert configuration.study.learner.gamma == 1.0 and isinstance(configuration.study.learner.alpha, float)
    assert refusal(numeric_study(episodes=2.5)) == "episodes: expected an integer, got 2.5"
    assert refusal(numeric_study(episodes=None)) == "episodes: expected a number (an integer), got nothing (null)"


def test_a_study_file_says_true_and_quoted_numbers_and_the_cli_refuses_them(tmp_path):
    for text, said in (("episodes: true", "episodes: expected a number (an integer), got the boolean true"),
                       ("episodes: '100'", "episodes: expected a number (an integer), got the string '100'")):
        study = yaml.safe_dump(tiny_linear_study(seeds=1)).replace("episodes: 30", text)
        (tmp_path / "s.yaml").write_text(study)
        assert said in refused(["run", str(tmp_path / "s.yaml"), "--out", str(tmp_path / "run")])
        assert not (tmp_path / "run").exists()
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(tiny_linear_study(seeds=1)))
    assert "seed: expected a number (an integer), got the boolean true" in refused(
        ["run", str(tmp_path / "s.yaml"), "--set", "seed=yes"])


def test_scientific_notation_in_a_study_file_is_a_number(tmp_path):
    study = yaml.safe_dump(tiny_linear_study(grid={})).replace("alpha: 0.005", "alpha: 5e-3")
    assert "5e-3" in study
    (tmp_path / "s.yaml").write_text(study)
    _, (configuration,) = expand(read_study(tmp_path / "s.yaml"))
    assert configuration.study.learner.alpha == 0.005
    assert expand(apply_overrides(read_study(tmp_path / "s.yaml"), {}))[1][0].study.learner.alpha == 0.005


def test_the_python_api_refuses_them_too():
    with pytest.raises(UserError, match=r"^episodes: expected a number \(an integer\), got the boolean true$"):
        prepare(tiny_linear_study(), episodes=True)
    with pytest.raises(UserError, match=r"^in configuration \(learner.alpha='0.1'\): learner.alpha: expected a number"):
        prepare(tiny_linear_study(grid={"learner.alpha": ["0.1"]}))


# ------------------------------------------------------------------ point 7: short, safe messages
def test_printable_shows_control_characters_as_escapes_and_leaves_text_alone():
    assert printable("\x1b[31mred\x1b[0m") == "\\x1b[31mred\\x1b[0m"
    assert printable("a\nb\tc\x00\x7f\x9b\u202e") == "a\\x0ab\\x09c\\x00\\x7f\\x9b\\u202e"
    assert printable("α ≥ 0.5, 漢字 😀 \\x1b") == "α ≥ 0.5, 漢字 😀 \\x1b"
    assert printable(printable("\x1b")) == printable("\x1b")


def test_every_user_error_is_one_short_line_with_its_control_characters_escaped():
    message = str(UserError("start " + "\x1b[2J" + "x" * 5000 + "\nend"))
    assert len(message) <= MAX_MESSAGE and ESC not in message and "\n" not in message
    assert message.startswith("start \\x1b[2Jxxx") and message.endswith("x end")


@pytest.mark.parametrize("changes", [
    {"cases": [{"label": "L" * 5000, "learner.alpha": -1}], "grid": {}},
    {"grid": {"learner.alpha": [-1], **{f"env.k{i}": ["v" * 200] for i in range(30)}}},
    {"learner": {"kind": "linear", "rule": "r" * 100_000, "alpha": 0.1, "gamma": 0.9}},
    {"k" * 100_000: 1},
    {"name": 5, "description": ["d" * 1000] * 1000},
])
def test_refusals_of_long_values_stay_within_the_limit(changes):
    with pytest.raises(UserError) as caught:
        prepare(tiny_linear_study(**changes))
    assert len(str(caught.value)) <= MAX_MESSAGE


def test_an_unknown_preset_is_refused_in_a_short_message_that_suggests_the_close_names():
    message = refused(["run", "mountaincar-shapin"])
    assert "did you mean mountaincar-shaping" in message and "tdlab presets" in message
    assert "unknown preset or file" in refused(["run", "n" * 5000])


def _assert_quotes_little_of(message: str, content: str, given, excerpt: int = 40) -> None:
    """``message`` is short, names ``given`` and holds no more than ``excerpt`` characters of ``content`` in a row."""
    assert len(message.strip()) <= MAX_MESSAGE + len("error: "), message
    assert str(given) in message.replace("\n", "")
    for start in range(0, max(len(content) - excerpt, 1), 7):
        assert content[start:start + excerpt + 1] not in message, message


def test_a_huge_one_line_file_that_is_not_yaml_is_not_quoted(tmp_path):
    content = "study: " + "".join(f"w{i} " for i in range(100_000)) + ": [unclosed"  # 0.7 MB, within the size limit
    assert 500_000 < len(content) < 1 << 20
    (tmp_path / "huge.yaml").write_text(content)
    message = refused(["run", str(tmp_path / "huge.yaml")])
    assert "not valid YAML" in message
    _assert_quotes_little_of(message, content, tmp_path / "huge.yaml")


def test_a_symlink_to_a_binary_file_names_the_link_and_quotes_a_few_bytes_at_most(tmp_path):
    target = tmp_path / "program"
    target.write_bytes(b"\x7fELF\x02\x01\x01" + bytes(range(256)) * 2000)
    os.symlink(target, tmp_path / "study.yaml")
    message = refused(["run", str(tmp_path / "study.yaml")])
    assert "not valid UTF-8" in message and ESC not in message
    assert len(message.strip()) <= MAX_MESSAGE + len("error: ")


@pytest.mark.parametrize("text", [
    "".join(f"SECRET line {i}: with: colons and words\n" for i in range(5000)),  # not YAML
    "".join(f"SECRET line {i} of a long text without a single key\n" for i in range(5000)),  # YAML: one string
    "".join(f"SECRET_{i}_{'k' * 200}: 1\n" for i in range(2000)),  # a mapping of unknown keys
])
def test_a_symlink_to_a_long_text_is_quoted_in_a_short_excerpt_at_most(tmp_path, text):
    target = tmp_path / "notes.txt"
    target.write_text(text)
    os.symlink(target, tmp_path / "study.yaml")
    message = refused(["run", str(tmp_path / "study.yaml")])
    assert message.count("SECRET") <= 1, message
    if "unknown key" in message:  # the file is a mapping: the first unknown key is named, in 80 characters at most
        _assert_quotes_little_of(message, text, "", excerpt=80)
    else:
        _assert_quotes_little_of(message, text, tmp_path / "study.yaml")


def test_labels_and_names_reach_the_terminal_with_their_control_characters_escaped(tmp_path):
    red, clear = "\x1b[31m", "\x1b[2J"
    study = tiny_linear_study(name=f"tiny{clear}", episodes=2, seeds=1, test_episodes=0, grid={},
                              cases=[{"label": f"{red}red case", "learner.alpha": 0.01},
                                     {"label": f"plain\rcase", "learner.alpha": 0.02}])
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(study))
    result = runner.invoke(app, ["run", str(tmp_path / "s.yaml"), "--out", str(tmp_path / "run"), "--no-plots",
                                 "--set", f"learner.alpha{red}=1"])
    assert result.exit_code == 2 and ESC not in result.output
    assert "learner.alpha\\x1b[31m: unknown key" in result.output
    result = runner.invoke(app, ["run", str(tmp_path / "s.yaml"), "--out", str(tmp_path / "run"), "--no-plots"])
    assert result.exit_code == 0, result.output
    assert ESC not in result.output and "\r" not in result.output
    assert "\\x1b[31mred case" in result.output and "plain\\x0dcase" in result.output
    assert "tiny\\x1b[2J" in result.output
