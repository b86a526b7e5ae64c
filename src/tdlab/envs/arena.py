"""Arena maps for the collision-avoidance robot: a file users can edit, validated.

A map (YAML or JSON, read with a safe loader) has::

    arena: {width: 800, height: 600}          # pixels, y grows downwards
    walls: [[x, y, width, height], …]         # rectangles
    target: [x, y, width, height]             # the target zone
    target_point: [x, y]                      # what distance/angle observations refer to
    start: {x: 700, y: 500, heading: 0}       # the car's centre; degrees, 0 = up, + = left
    car: {width: 35, height: 35}

The thesis arena ships as ``maps/thesis.yaml`` and is the default.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from tdlab.errors import UserError
from tdlab.excerpt import excerpt
from tdlab.reading import MAP_LIMITS, read_data_file

DEFAULT_MAP = "thesis"


@dataclass(frozen=True)
class Arena:
    """A validated map: every rectangle is ``(x, y, width, height)``."""

    width: float
    height: float
    walls: tuple[tuple[float, float, float, float], ...]
    target: tuple[float, float, float, float]
    target_point: tuple[float, float]
    start: tuple[float, float, float]  # x, y, heading in degrees
    car: tuple[float, float]  # width, height

    def car_rect(self, x: float, y: float) -> tuple[float, float, float, float]:
        w, h = self.car
        return (x - w / 2, y - h / 2, w, h)


def overlaps(a, b) -> bool:
    """Whether rectangles ``a`` and ``b`` share interior (touching edges do not count)."""
    return a[0] < b[0] + b[2] and b[0] < a[0] + a[2] and a[1] < b[1] + b[3] and b[1] < a[1] + a[3]


def inside(a, width: float, height: float) -> bool:
    return a[0] >= 0 and a[1] >= 0 and a[0] + a[2] <= width and a[1] + a[3] <= height


def _number(value: Any, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise UserError(f"{key}: needs a finite number (got {excerpt(value)})")
    return float(value)


def _rect(value: Any, key: str) -> tuple[float, float, float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 4:
        raise UserError(f"{key}: a rectangle is [x, y, width, height] (got {excerpt(value)})")
    x, y, w, h = (_number(v, f"{key}") for v in value)
    if w <= 0 or h <= 0:
        raise UserError(f"{key}: width and height must be > 0 (got {excerpt(value)})")
    return (x, y, w, h)


def parse_arena(data: Any, origin: str = "map") -> Arena:
    """Validate a map mapping; every error names the key and the value."""
    if not isinstance(data, dict):
        raise UserError(f"{origin}: a map is a mapping with arena, walls, target, start, car (got {type(data).__name__})")
    allowed = {"arena", "walls", "target", "target_point", "start", "car"}
    for key in data:
        if key not in allowed:
            raise UserError(f"{origin}: unknown key {excerpt(key)} (a map has {', '.join(sorted(allowed))})")
    for key in ("arena", "walls", "target", "start"):
        if key not in data:
            raise UserError(f"{origin}: required key {excerpt(key)} is missing")
    arena = data["arena"]
    if not isinstance(arena, dict):
        raise UserError(f"{origin}.arena: needs {{width, height}} (got {excerpt(arena)})")
    width = _number(arena.get("width"), f"{origin}.arena.width")
    height = _number(arena.get("height"), f"{origin}.arena.height")
    if width <= 0 or height <= 0:
        raise UserError(f"{origin}.arena: width and height must be > 0 (got {excerpt(arena)})")
    walls = data["walls"]
    if not isinstance(walls, list):
        raise UserError(f"{origin}.walls: needs a list of [x, y, width, height] (got {excerpt(walls)})")
    walls = tuple(_rect(w, f"{origin}.walls.{i}") for i, w in enumerate(walls))
    target = _rect(data["target"], f"{origin}.target")
    if not inside(target, width, height):
        raise UserError(f"{origin}.target: {list(target)} is not inside the {width:g}×{height:g} arena")
    point = data.get("target_point", [target[0] + target[2] / 2, target[1] + target[3] / 2])
    if not isinstance(point, (list, tuple)) or len(point) != 2:
        raise UserError(f"{origin}.target_point: needs [x, y] (got {excerpt(point)})")
    point = (_number(point[0], f"{origin}.target_point"), _number(point[1], f"{origin}.target_point"))
    car = data.get("car", {"width": 35, "height": 35})
    if not isinstance(car, dict):
        raise UserError(f"{origin}.car: needs {{width, height}} (got {excerpt(car)})")
    car_size = (_number(car.get("width"), f"{origin}.car.width"), _number(car.get("height"), f"{origin}.car.height"))
    if car_size[0] <= 0 or car_size[1] <= 0:
        raise UserError(f"{origin}.car: width and height must be > 0 (got {excerpt(car)})")
    start = data["start"]
    if not isinstance(start, dict):
        raise UserError(f"{origin}.start: needs {{x, y, heading}} (got {excerpt(start)})")
    pose = (_number(start.get("x"), f"{origin}.start.x"), _number(start.get("y"), f"{origin}.start.y"),
            _number(start.get("heading", 0.0), f"{origin}.start.heading"))
    result = Arena(width, height, walls, target, point, pose, car_size)
    rect = result.car_rect(pose[0], pose[1])
    if not inside(rect, width, height):
        raise UserError(f"{origin}.start: the car at ({pose[0]:g}, {pose[1]:g}) is not inside the arena")
    for i, wall in enumerate(walls):
        if overlaps(rect, wall):
            raise UserError(f"{origin}.start: the car at ({pose[0]:g}, {pose[1]:g}) overlaps wall {i} {list(wall)}")
    if overlaps(rect, target):
        raise UserError(f"{origin}.start: the car at ({pose[0]:g}, {pose[1]:g}) starts inside the target zone")
    return result


def load_arena(source: str | Path | dict | None = None) -> Arena:
    """The default map, a map file (YAML or JSON), or a mapping."""
    if isinstance(source, dict):
        return parse_arena(source)
    if source is None or source == DEFAULT_MAP:
        text = resources.files("tdlab.envs").joinpath("maps", f"{DEFAULT_MAP}.yaml").read_text()
        return parse_arena(yaml.safe_load(text), f"map {DEFAULT_MAP}")
    path = Path(str(source))
    if not path.is_file():
        raise UserError(f"env.map: no map file found at {excerpt(str(path))}")
    try:
        data = read_data_file(path, MAP_LIMITS, "map file")  # bounded: size, UTF-8, nesting, aliases
    except UserError as exc:
        raise UserError(f"env.map: {exc}") from None
    return parse_arena(data, f"map {path}")
