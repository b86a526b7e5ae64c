"""Hostile user files: every one is refused at once with a short message that names the file and the problem."""

from __future__ import annotations

import contextlib
import json
import tracemalloc

import pytest
import yaml
from typer.testing import CliRunner

from tdlab.cli import app
from tdlab.envs.arena import load_arena
from tdlab.errors import UserError
from tdlab.excerpt import MAX_MESSAGE, excerpt, shorten_message
from tdlab.reading import MAP_LIMITS, STUDY_LIMITS, json_depth_exceeds, load_yaml, read_yaml
from tdlab.runtime import MAX_POLICY_DEPTH, Policy, PolicyError

from conftest import tiny_linear_study

runner = CliRunner()

#: A few hundred bytes that expand to 9⁸ ≈ 4.3·10⁷ strings.
ALIAS_BOMB = "".join(
    f"{name}: &{name} [{', '.join([f'*{prev}'] * 9) if prev else ', '.join(['x'] * 9)}]\n"
    for prev, name in zip([None, "a", "b", "c", "d", "e", "f", "g"], "abcdefgh")
) + "name: *h\n"


def refusal(args: list[str]) -> str:
    """Run the CLI; assert it refused (exit 2, no traceback, one short message) and return the message."""
    result = runner.invoke(app, args)
    assert result.exit_code == 2, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    message = result.output.strip()
    assert message.startswith("error:") and "Traceback" not in message, message
    assert len(message) <= MAX_MESSAGE + len("error: "), message
    return message


@contextlib.contextmanager
def nothing_constructed():
    """Fail if YAML is constructed into objects (a refusal must come from the event pass alone)."""
    import tdlab.reading

    def refuse(*args, **kwargs):
        raise AssertionError("the document was constructed: the limits were not checked first")

    original = tdlab.reading.yaml.load
    tdlab.reading.yaml.load = refuse
    try:
        yield
    finally:
        tdlab.reading.yaml.load = original


@contextlib.contextmanager
def allocates_at_most(n_bytes: int):
    """Fail if the block allocates more than ``n_bytes`` at its peak (Python allocations, tracemalloc)."""
    tracemalloc.start()
    try:
        yield
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak <= n_bytes, f"peak allocation {peak:,} bytes > {n_bytes:,}"


def test_an_alias_bomb_is_refused_before_anything_is_built_with_a_short_message(tmp_path):
    assert len(ALIAS_BOMB) < 400
    path = tmp_path / "bomb.yaml"
    path.write_text(ALIAS_BOMB)
    with nothing_constructed(), allocates_at_most(4 << 20):
        message = refusal(["run", str(path), "--out", str(tmp_path / "run")])
    assert "bomb.yaml" in message and "expands to more than 100,000 values" in message and "line" in message
    assert not (tmp_path / "run").exists()


def test_a_study_that_is_not_utf8_names_the_file_and_the_byte_offset(tmp_path):
    path = tmp_path / "latin1.yaml"
    path.write_bytes("name: café\n".encode("latin-1"))
    message = refusal(["run", str(path)])
    assert "latin1.yaml" in message and "not valid UTF-8 at byte 9" in message


def test_a_byte_order_mark_is_fine(tmp_path):
    path = tmp_path / "bom.yaml"
    path.write_bytes(b"\xef\xbb\xbfname: x\n")
    assert read_yaml(path, STUDY_LIMITS, "study file") == {"name": "x"}


def test_a_study_file_over_the_size_limit_is_refused_before_it_is_read_whole(tmp_path):
    path = tmp_path / "huge.yaml"
    with open(path, "wb") as handle:
        handle.write(b"name: x\n")
        handle.truncate(8 << 30)  # a sparse 8 GiB file: reading it whole would allocate 8 GiB
    with allocates_at_most(STUDY_LIMITS.max_bytes + (1 << 20)):
        message = refusal(["run", str(path)])
    assert "larger than 1.0 MiB" in message and "huge.yaml" in message


@pytest.mark.parametrize("text, expected", [
    ("a: " + "[" * 40 + "]" * 40, "nested deeper than 32 levels"),
    ("a: &x [1, *x]", "recursive structure"),
    ("a: *nowhere", "used before its anchor"),
    ("name: a\nname: b", "key 'name' appears twice"),
    ("seeds: " + "9" * 5000, "a value cannot be read"),
    ("a: !!python/object/apply:os.system [ls]", "could not determine a constructor"),
    ("a: 1\n---\nb: 2", "not valid YAML"),
    ("a: [1, 2", "not valid YAML"),
    ("a: \x07", "not valid YAML"),
])
def test_hostile_yaml_is_refused_with_the_reason(text, expected):
    with pytest.raises(UserError, match=expected) as caught:
        load_yaml(text, "study.yaml")
    assert str(caught.value).startswith("study.yaml: ") and len(str(caught.value)) < MAX_MESSAGE


def test_aliases_that_expand_little_are_read_as_usual():
    assert load_yaml("base: &b {alpha: 0.1}\nother: *b\n", "t") == {"base": {"alpha": 0.1}, "other": {"alpha": 0.1}}


def test_an_alias_bomb_in_a_set_value_is_refused(tmp_path):
    study = tmp_path / "s.yaml"
    study.write_text(yaml.safe_dump(tiny_linear_study()))
    assert load_yaml("[&a [x, x], *a, *a]", "--set description") == [["x", "x"]] * 3  # a few aliases are fine
    flow = "{" + ", ".join(line.replace(": ", ": ", 1) for line in ALIAS_BOMB.strip().splitlines()) + "}"
    with nothing_constructed():
        message = refusal(["run", str(study), "--set", f"description={flow}"])
    assert "--set description" in message and "expands to more than" in message


def test_a_validation_error_quotes_only_an_excerpt_of_a_huge_value(tmp_path):
    study = tiny_linear_study()
    study["name"] = list(range(50_000))
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(study))
    message = refusal(["run", str(path)])
    assert message.startswith("error: name:") and "[0, 1, 2, 3, ...]" in message


def test_an_unknown_key_of_megabyte_length_is_named_by_its_beginning(tmp_path):
    study = tiny_linear_study()
    study["k" * 500_000] = 1
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(study))
    message = refusal(["run", str(path)])
    assert "kkkk" in message and "unknown key" in message


def test_excerpts_are_short_whatever_the_value_and_never_walk_all_of_it():
    shared = ["x"] * 10
    for _ in range(7):
        shared = [shared] * 10  # 10⁸ strings behind a few hundred list objects: a full repr is 600 MB
    with allocates_at_most(1 << 20):
        assert len(excerpt(shared)) <= 60
        assert len(excerpt("y" * 10**6)) <= 60
    long = "a" * 1000 + " middle " + "z" * 1000
    cut = shorten_message(long)
    assert len(cut) <= MAX_MESSAGE and cut.startswith("aaa") and cut.endswith("zzz")


# ----------------------------------------------------------------------------- map files


def test_hostile_map_files_are_refused_with_the_file_named(tmp_path):
    bomb = tmp_path / "bomb.yaml"
    bomb.write_text(ALIAS_BOMB)
    latin = tmp_path / "latin.yaml"
    latin.write_bytes(b"arena: {width: 800}\nwalls: [] # \xe9t\xe9\n")
    deep = tmp_path / "deep.json"
    deep.write_text('{"walls": ' + "[" * 100 + "]" * 100 + "}")
    big = tmp_path / "big.yaml"
    big.write_bytes(b"#" * (MAP_LIMITS.max_bytes + 1))
    cases = [(bomb, "expands to more than"), (latin, "not valid UTF-8 at byte 32"), (deep, "nested deeper than 16"),
             (big, "larger than 4.0 MiB")]
    for path, expected in cases:
        with pytest.raises(UserError, match=expected) as caught:
            load_arena(path)
        assert str(caught.value).startswith(f"env.map: {path}") and len(str(caught.value)) < MAX_MESSAGE


def test_a_map_error_quotes_an_excerpt_of_the_bad_value(tmp_path):
    path = tmp_path / "m.yaml"
    data = yaml.safe_load(open(__import__("tdlab").envs.arena.__file__.replace("arena.py", "maps/thesis.yaml")))
    data["walls"][2] = list(range(100_000))
    path.write_text(json.dumps(data))
    path = path.rename(tmp_path / "m.json")
    with pytest.raises(UserError, match=r"walls\.2: a rectangle is \[x, y, width, height\] \(got \[0, 1, 2, 3, \.\.\.\]\)"):
        load_arena(path)


def test_a_map_given_in_a_study_is_read_with_the_same_limits(tmp_path):
    bomb = tmp_path / "bomb.yaml"
    bomb.write_text(ALIAS_BOMB)
    study = {"name": "m", "env": {"id": "tdlab/CollisionAvoidance-v0", "map": str(bomb), "max_episode_steps": 5},
             "features": {"kind": "bins", "preset": "thesis"}, "learner": {"kind": "tabular", "alpha": 0.1, "gamma": 0.9},
             "episodes": 2, "seeds": 1}
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(study))
    message = refusal(["run", str(path), "--out", str(tmp_path / "run")])
    assert "env.map" in message and "expands to more than" in message


def test_a_run_folders_config_is_read_with_the_study_limits(tmp_path):
    folder = tmp_path / "run"
    folder.mkdir()
    for name in ("episodes.parquet", "agents.csv", "run.json"):
        (folder / name).write_text("")
    (folder / "config.yaml").write_text(ALIAS_BOMB)
    message = refusal(["plot", str(folder)])
    assert "config.yaml" in message and "expands to more than" in message


# ----------------------------------------------------------------------------- policy files


def small_policy() -> dict:
    return {"format": "tdlab-policy", "version": 1, "tdlab_version": "0.1.0", "env_id": "MountainCar-v0",
            "study": "s", "agent": 0, "observation": ["position", "velocity"], "n_actions": 2,
            "action_names": ["left", "right"],
            "features": {"kind": "bins", "bins": [2, 2], "low": [-1.2, -0.07], "high": [0.6, 0.07]},
            "q_table": [[0.0, 1.0], [1.0, 0.0], [0.5, 0.5], [0.0, 0.0]]}


def test_hostile_policy_files_are_refused_with_the_file_named(tmp_path):
    good = tmp_path / "good.json"
    good.write_text(json.dumps(small_policy()))
    assert Policy.load(good).act([0.0, 0.0]) in (0, 1)
    with pytest.raises(PolicyError, match="larger than 100 bytes"):
        Policy.load(good, max_bytes=100)
    latin = tmp_path / "latin.json"
    latin.write_bytes(json.dumps(small_policy()).replace('"s"', '"\u00e9"').encode("latin-1"))
    with pytest.raises(PolicyError, match=r"latin\.json: not valid UTF-8 at byte \d+"):
        Policy.load(latin)
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(PolicyError, match=f"nested deeper than {MAX_POLICY_DEPTH} levels"):
        Policy.load(deep)
    sparse = tmp_path / "sparse.json"
    with open(sparse, "wb") as handle:
        handle.truncate(8 << 30)
    with allocates_at_most(1 << 20), pytest.raises(PolicyError, match="larger than 1000 bytes"):
        Policy.load(sparse, max_bytes=1000)


def test_the_depth_check_answers_on_inputs_built_to_make_a_regex_backtrack():
    # Linear by construction (escapes removed first, then strings are "[^"]*"); benchmarks/bench_hostile.py
    # times these inputs against a backtracking pattern.
    assert not json_depth_exceeds('"\\' * 300_000, 8) and not json_depth_exceeds('"' * 300_001, 8)
    assert json_depth_exceeds("[" * 300_000 + "]" * 300_000, 8)
    assert not json_depth_exceeds('{"a": "' + "[" * 300_000 + '"}', 8)
    assert json_depth_exceeds("[" * 9 + "]" * 9, 8) and not json_depth_exceeds("[" * 8 + "]" * 8, 8)
    assert not json_depth_exceeds('{"a": "[[[[[[[[[[[[", "b": "\\"]]]"}', 2)


def test_a_policy_error_quotes_an_excerpt_of_a_huge_value(tmp_path):
    data = small_policy()
    data["study"] = list(range(100_000))
    path = tmp_path / "p.json"
    path.write_text(json.dumps(data))
    with pytest.raises(PolicyError) as caught:
        Policy.load(path)
    assert "study: must be a string (got [0, 1, 2, 3, ...])" in str(caught.value) and len(str(caught.value)) < 200


# ----------------------------------------------------------------------------- run folders


def test_a_damaged_run_folder_is_refused_naming_the_damaged_file(tmp_path):
    import shutil

    study = tmp_path / "s.yaml"
    study.write_text(yaml.safe_dump(tiny_linear_study(episodes=4, seeds=1, grid={})))
    good = tmp_path / "good"
    assert runner.invoke(app, ["run", str(study), "--out", str(good), "--no-plots"]).exit_code == 0
    damages = {"episodes.parquet": b"garbage", "agents.csv": b"a,b\n1,2\n", "run.json": b"{",
               "learned.npz": b"not a zip", "summary.csv": b"\x00\x01\x02"}
    for name, content in damages.items():
        folder = tmp_path / f"damaged-{name}"
        shutil.copytree(good, folder)
        (folder / name).write_bytes(content)
        message = refusal(["plot", str(folder)])
        assert f"{name}:" in message, message
    message = refusal(["export", str(tmp_path / "damaged-learned.npz"), "--agent", "0",
                          "--out", str(tmp_path / "p.json")])
    assert "learned.npz" in message and not (tmp_path / "p.json").exists()


def test_a_pipe_or_a_device_as_a_study_or_map_file_is_refused_at_once(tmp_path):
    """A FIFO with no writer would block the reader forever, and a device would stream without end."""
    import os

    fifo = tmp_path / "study.yaml"
    os.mkfifo(fifo)
    message = refusal(["run", str(fifo), "--out", str(tmp_path / "out")])
    assert "not a regular file" in message
    for path in (fifo, "/dev/zero"):
        with pytest.raises(UserError, match="not a regular file"):
            read_yaml(path, MAP_LIMITS, "map file")
    assert not (tmp_path / "out").exists()
