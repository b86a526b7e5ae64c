"""Bounded reading of user files: study files, map files, a run folder's config.

Every file a user hands tdlab is untrusted.  It is read here, with limits
that hold before any large allocation happens:

1. **size**: at most ``limits.max_bytes`` bytes are read (one byte more tells a
   file that is too large; a huge file is never loaded whole);
2. **encoding**: strict UTF-8 (a leading byte-order mark is allowed); a bad byte
   is reported with the file's name and the byte offset;
3. **structure**: a first pass over the YAML *events* (libyaml's parser, no
   objects built) counts the nesting depth and the number of values the file
   expands to, following every alias, and stops at the first limit exceeded.
   A few hundred bytes of nested aliases that would expand to 10⁸ values are
   refused after at most ``max_nodes`` counted values, in milliseconds.  An alias
   that refers to the collection it is in (a recursive structure) and a key
   repeated in one mapping are refused too.
4. only then is the document constructed, with PyYAML's *safe* constructor
   (plain data: no Python objects, ever).

Messages name the file and, for YAML errors, the line and column; they quote
at most a short excerpt of any value (see :mod:`tdlab.excerpt`).  JSON files
(map files may be JSON) get the same limits: the size before parsing, the
nesting depth before parsing (a fast bracket scan), and a UTF-8 check.
"""

from __future__ import annotations

import json
import os
import re
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from tdlab.errors import UserError
from tdlab.excerpt import excerpt, shorten
from tdlab.runtime import json_depth_exceeds  # the policy reader's check: one implementation


class _Loader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):  # libyaml when present: ~10× faster, same results
    """PyYAML's safe loader, reading ``1e-3`` as the number YAML 1.2 (and every JSON reader) makes it.

    YAML 1.1 wants a dot in a float (``1.0e-3``), so PyYAML reads ``alpha: 1e-3``
    as the string ``'1e-3'``; the schema takes no string for a number, so a
    study would be refused for the most common way to write a step size.
    """


_Loader.add_implicit_resolver("tag:yaml.org,2002:float", re.compile(r"^[-+]?[0-9][0-9_]*(\.[0-9_]*)?[eE][-+]?[0-9]+$"),
                              list("-+0123456789"))
_LOADER = _Loader


@dataclass(frozen=True)
class Limits:
    """What one kind of user file may be: bytes on disk, nesting depth, values after alias expansion."""

    max_bytes: int
    max_depth: int
    max_nodes: int


#: Study files (and a run folder's ``config.yaml``, and ``--set`` values).
STUDY_LIMITS = Limits(max_bytes=1 << 20, max_depth=32, max_nodes=100_000)
#: Arena map files (YAML or JSON).
MAP_LIMITS = Limits(max_bytes=4 << 20, max_depth=16, max_nodes=500_000)


def size_text(n_bytes: float) -> str:
    """``1536`` → ``'1.5 KiB'``: a byte count as people read it."""
    value = float(n_bytes)
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if value < 1024 or unit == "PiB":
            return f"{value:.0f} B" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1024
    raise AssertionError  # pragma: no cover


# ------------------------------------------------------------------ bytes → text
def read_bytes(path: str | Path, limits: Limits, what: str) -> bytes:
    """The bytes of ``path``, refusing a file larger than ``limits.max_bytes`` before reading it whole."""
    path = Path(path)
    try:
        # Non-blocking, and only a regular file: a FIFO or a device would otherwise wait (or stream) forever.
        descriptor = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
        with open(descriptor, "rb") as handle:
            status = os.fstat(handle.fileno())
            if stat.S_ISDIR(status.st_mode):
                raise IsADirectoryError
            if not stat.S_ISREG(status.st_mode):
                raise UserError(f"{excerpt(str(path))}: is not a regular file (a pipe or a device); give a {what}")
            if status.st_size > limits.max_bytes:
                raise UserError(f"{path}: the {what} is larger than {size_text(limits.max_bytes)}, the limit for a {what}")
            data = handle.read(limits.max_bytes + 1)
    except IsADirectoryError:
        raise UserError(f"{path}: is a folder, not a {what}") from None
    except OSError as exc:
        raise UserError(f"{path}: cannot read the {what} ({exc.strerror or exc})") from None
    except UserError:
        raise
    except ValueError:  # a NUL character in the name (possible from Python, not from a shell)
        raise UserError(f"{excerpt(str(path))}: cannot read the {what} (the name holds a NUL character)") from None
    if len(data) > limits.max_bytes:
        raise UserError(f"{path}: the {what} is larger than {size_text(limits.max_bytes)}, the limit for a {what}")
    return data


def decode(data: bytes, origin: str) -> str:
    """Strict UTF-8 text of ``data`` (a leading byte-order mark dropped), or a message with the byte offset."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        bad = data[exc.start:exc.start + 4].hex(" ")
        raise UserError(f"{origin}: not valid UTF-8 at byte {exc.start} (bytes {bad}: {exc.reason}); "
                        "save the file as UTF-8 text") from None
    return text[1:] if text.startswith("\ufeff") else text


def read_text(path: str | Path, limits: Limits, what: str) -> str:
    """A user's text file, bounded in size and decoded as strict UTF-8."""
    return decode(read_bytes(path, limits, what), str(path))


# ------------------------------------------------------------------ YAML
def _where(mark) -> str:
    return f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""


def _yaml_problem(exc: yaml.YAMLError) -> str:
    if isinstance(exc, yaml.MarkedYAMLError):
        mark = exc.problem_mark or exc.context_mark
        problem = exc.problem or exc.context or "not valid YAML"
        return f"{shorten(problem, 120)}{_where(mark)}"
    return shorten(str(exc), 120)


class _Open:
    """A collection being counted in :func:`check_structure`."""

    __slots__ = ("anchor", "size", "is_mapping", "keys", "position")

    def __init__(self, anchor, is_mapping: bool):
        self.anchor = anchor
        self.size = 1
        self.is_mapping = is_mapping
        self.keys: set | None = set() if is_mapping else None
        self.position = 0  # items seen: in a mapping, even positions are keys


def check_structure(text: str, origin: str, limits: Limits) -> None:
    """Refuse YAML ``text`` that nests deeper than ``limits.max_depth`` or expands past ``limits.max_nodes`` values.

    Runs on the parser's events only, so nothing is built.  Each alias counts
    as the full size of the value it names (that is what a reader of the data
    will walk), and the count stops at the first value past the limit.
    """
    sizes: dict[str, int] = {}  # anchor → expanded size of its (finished) value
    stack: list[_Open] = []
    counted = 0  # values met so far, each alias counted as the size of what it names

    def count(size: int, mark) -> None:
        nonlocal counted
        counted += size
        if stack:
            stack[-1].size += size
        if counted > limits.max_nodes:
            raise UserError(f"{origin}: expands to more than {limits.max_nodes:,} values{_where(mark)} "
                            "(an alias counts as many values as it names, each time it is used)")

    def item(key, mark) -> None:
        """Note one item of the open collection; refuse a key seen before in the same mapping."""
        top = stack[-1] if stack else None
        if top is None or not top.is_mapping:
            return
        if top.position % 2 == 0 and key is not None:
            if key in top.keys:
                raise UserError(f"{origin}: key {excerpt(key[-1])} appears twice in one mapping{_where(mark)}")
            top.keys.add(key)
        top.position += 1

    try:
        for event in yaml.parse(text, Loader=_LOADER):
            mark = getattr(event, "start_mark", None)
            if isinstance(event, (yaml.SequenceStartEvent, yaml.MappingStartEvent)):
                item(None, mark)
                if len(stack) >= limits.max_depth:
                    raise UserError(f"{origin}: nested deeper than {limits.max_depth} levels{_where(mark)}")
                count(1, mark)
                stack.append(_Open(event.anchor, isinstance(event, yaml.MappingStartEvent)))
            elif isinstance(event, (yaml.SequenceEndEvent, yaml.MappingEndEvent)):
                done = stack.pop()
                if stack:
                    stack[-1].size += done.size
                if done.anchor is not None:
                    sizes[done.anchor] = done.size
            elif isinstance(event, yaml.ScalarEvent):
                item((event.tag, bool(event.implicit[0]), event.value), mark)
                count(1, mark)
                if event.anchor is not None:
                    sizes[event.anchor] = 1
            elif isinstance(event, yaml.AliasEvent):
                item(None, mark)
                if event.anchor not in sizes:
                    name = shorten(event.anchor, 40)
                    if any(o.anchor == event.anchor for o in stack):
                        raise UserError(f"{origin}: alias *{name} refers to a value that contains it "
                                        f"(a recursive structure){_where(mark)}")
                    raise UserError(f"{origin}: alias *{name} is used before its anchor &{name} is defined"
                                    f"{_where(mark)}")
                count(sizes[event.anchor], mark)
    except yaml.YAMLError as exc:
        raise UserError(f"{origin}: not valid YAML ({_yaml_problem(exc)})") from None


def load_yaml(text: str, origin: str, limits: Limits = STUDY_LIMITS) -> Any:
    """Plain data of YAML ``text`` (one document), after :func:`check_structure`; never Python objects."""
    try:
        n_bytes = len(text.encode("utf-8"))
    except UnicodeEncodeError as exc:  # a command-line argument with bytes that are not UTF-8 (surrogate escapes)
        raise UserError(f"{origin}: not valid UTF-8 at character {exc.start} (a byte that is not UTF-8 text)") from None
    if n_bytes > limits.max_bytes:
        raise UserError(f"{origin}: longer than {size_text(limits.max_bytes)}, the limit")
    check_structure(text, origin, limits)
    try:
        return yaml.load(text, Loader=_LOADER)  # noqa: S506 - the safe loader (CSafeLoader or SafeLoader)
    except yaml.YAMLError as exc:
        raise UserError(f"{origin}: not valid YAML ({_yaml_problem(exc)})") from None
    except (ValueError, OverflowError, TypeError, RecursionError) as exc:
        # e.g. an integer of more than 4300 digits, a date out of range, an unhashable key
        raise UserError(f"{origin}: a value cannot be read ({shorten(str(exc), 120)})") from None


def read_yaml(path: str | Path, limits: Limits, what: str) -> Any:
    """Plain data of a user's YAML file, read with every limit of ``limits``."""
    return load_yaml(read_text(path, limits, what), str(path), limits)


# ------------------------------------------------------------------ JSON
def load_json(text: str, origin: str, limits: Limits) -> Any:
    """Plain data of JSON ``text``, refusing nesting past ``limits.max_depth`` before parsing."""
    if json_depth_exceeds(text, limits.max_depth):
        raise UserError(f"{origin}: nested deeper than {limits.max_depth} levels")
    try:
        return json.loads(text)
    except (ValueError, RecursionError) as exc:  # JSONDecodeError, or an integer of more than 4300 digits
        raise UserError(f"{origin}: not valid JSON ({shorten(str(exc), 120)})") from None


def read_data_file(path: str | Path, limits: Limits, what: str) -> Any:
    """A user's data file: JSON if it ends in ``.json``, YAML otherwise, with every limit of ``limits``."""
    text = read_text(path, limits, what)
    if Path(path).suffix.lower() == ".json":
        return load_json(text, str(path), limits)
    return load_yaml(text, str(path), limits)
