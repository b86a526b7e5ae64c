"""Drawing the collision-avoidance robot with pygame, for ``tdlab/CollisionAvoidance-v0``.

What: :class:`RobotRenderer` draws one frame of the arena at one pixel per map
pixel (``arena.width × arena.height``, y downwards as in the map file):

- a light background, the walls as dark rectangles, the target zone as a
  translucent green rectangle and the ``target_point`` as a dark green dot
  with a ring (the point the distance/angle observations refer to);
- the sensor rays: ray i leaves the car's centre at angle ``heading + rays[i]``
  and is as long as the kernel's own :func:`tdlab.envs.robot.ray_distance`
  says — the value the agent observes — coloured by that distance (red under
  :data:`NEAR`, orange under :data:`MIDDLE`, green otherwise), with a dot at
  its end;
- the car: its ``arena.car`` rectangle (35 × 35 in the thesis map) centred on
  ``(x, y)`` and rotated by the heading (0 = up, positive = counter-clockwise),
  with a white arrow pointing to its front.  It is drawn over the rays, so they
  seem to leave from the car's edge.

``rgb_array`` mode returns the frame as an ``(height, width, 3)`` ``uint8``
array; ``human`` mode shows it in a window, pumps the window's events and
ticks at ``fps``.

Why a renderer of its own: the environment is tdlab's (the thesis robot), and
a frame is most useful when it shows what the agent senses.  So the rays are
not redrawn by a geometry of their own but measured with the same numba
kernel the environment steps with — sampled every ``ray_step`` px, so a ray
may end up to ``ray_step`` px inside a wall, exactly as observed.  The map
never changes during an episode, so background, walls and target are drawn
once into a static layer that every frame starts from.

Note that the car is drawn rotated while the kernel's collision test keeps its
rectangle axis-aligned (see :mod:`tdlab.envs.robot`); near a wall at an oblique
heading the picture and the collision box differ by a few pixels.

``rgb_array`` never opens a display, so it works headless without any SDL
driver; ``human`` needs a display (``SDL_VIDEODRIVER=dummy`` for a headless
one, as the tests do).
"""

from __future__ import annotations

import math

import numpy as np

from tdlab.envs import robot
from tdlab.envs.arena import Arena
from tdlab.envs.pygame_window import SurfaceRenderer, pygame  # pygame, or the render extra's message
from pygame import gfxdraw  # after pygame_window has checked that pygame is installed

BACKGROUND = (245, 245, 240)
WALL = (45, 45, 55)
TARGET_RGBA = (40, 180, 70, 90)      # the target zone, blended over whatever lies below it
TARGET_POINT = (0, 110, 40)
CAR = (40, 90, 200)
CAR_OUTLINE = (15, 30, 80)
CAR_FRONT = (255, 255, 255)
RAY_RED, RAY_ORANGE, RAY_GREEN = (220, 30, 30), (245, 145, 20), (30, 170, 60)
NEAR, MIDDLE = 100.0, 200.0          # ray colour thresholds in pixels: red below NEAR, orange below MIDDLE
RAY_WIDTH = 2
RAY_DOT_RADIUS = 4
TARGET_POINT_RADIUS = 4
DEPTH = 32                           # every surface is 32-bit, so colours are exact in both modes


def _blend(rgba, below) -> tuple[int, int, int]:
    """The colour pygame's alpha blit gives ``rgba`` over an opaque ``below`` (exact, not a formula)."""
    dst = pygame.Surface((1, 1), 0, DEPTH)
    dst.fill(below)
    src = pygame.Surface((1, 1), pygame.SRCALPHA, DEPTH)
    src.fill(rgba)
    dst.blit(src, (0, 0))
    return tuple(dst.get_at((0, 0)))[:3]


#: The target zone's colour over the background, as it appears in a frame.
TARGET = _blend(TARGET_RGBA, BACKGROUND)


def ray_colour(distance: float) -> tuple[int, int, int]:
    """Red under :data:`NEAR` px, orange under :data:`MIDDLE` px, green otherwise."""
    if distance < NEAR:
        return RAY_RED
    if distance < MIDDLE:
        return RAY_ORANGE
    return RAY_GREEN


def _pixel_span(start: float, size: float) -> tuple[int, int]:
    """The pixels ``i`` whose centre ``i + 0.5`` lies in ``[start, start + size)`` (the kernel's test), as ``(first, count)``."""
    first = math.ceil(start - 0.5)
    return first, max(math.ceil(start + size - 0.5) - first, 0)


def _rect(x: float, y: float, w: float, h: float) -> pygame.Rect:
    left, width = _pixel_span(x, w)
    top, height = _pixel_span(y, h)
    return pygame.Rect(left, top, width, height)


class RobotRenderer(SurfaceRenderer):
    """Draws the car, its sensor rays and the arena of a collision-avoidance map (see :mod:`tdlab.envs.robot`).

    ``arena`` is the env's :class:`~tdlab.envs.arena.Arena` and ``params`` its
    kernel parameter vector (:func:`robot.make_params`: rays, range, step).
    ``draw(state)`` returns the frame (``rgb_array``) or shows it (``human``,
    returns ``None``); ``close()`` releases the window.
    """

    caption = "tdlab — collision avoidance"

    def __init__(self, arena: Arena, params, render_mode: str = "rgb_array", fps: float = 30):
        super().__init__(math.ceil(arena.width), math.ceil(arena.height), render_mode, fps)
        self.arena = arena
        self.params = np.asarray(params, dtype=np.float64).copy()
        n_rays = int(self.params[robot.P_N_RAYS])
        self.rays = [float(a) for a in self.params[robot.P_RAYS:robot.P_RAYS + n_rays]]
        self.target_colour = TARGET
        self._static = self._static_layer()

        if render_mode == "human":
            self.open_window()

    def _static_layer(self) -> pygame.Surface:
        """Background, walls, target zone and target point: everything that never moves."""
        surf = pygame.Surface((self.width, self.height), 0, DEPTH)
        surf.fill(BACKGROUND)
        for wall in self.arena.walls:
            surf.fill(WALL, _rect(*wall))
        zone = _rect(*self.arena.target)
        overlay = pygame.Surface(zone.size, pygame.SRCALPHA, DEPTH)
        overlay.fill(TARGET_RGBA)
        surf.blit(overlay, zone.topleft)
        px, py = (int(round(v)) for v in self.arena.target_point)
        gfxdraw.aacircle(surf, px, py, TARGET_POINT_RADIUS + 3, TARGET_POINT)
        gfxdraw.filled_circle(surf, px, py, TARGET_POINT_RADIUS, TARGET_POINT)
        return surf

    def ray_ends(self, state) -> list[tuple[float, float, float]]:
        """Each ray's ``(end_x, end_y, distance)``, measured by the kernel as the agent observes it."""
        x, y, heading = float(state[0]), float(state[1]), float(state[2])
        ends = []
        for offset in self.rays:
            angle = heading + offset
            distance = float(robot.ray_distance(self.params, x, y, angle))
            theta = math.radians(angle)
            ends.append((x - distance * math.sin(theta), y - distance * math.cos(theta), distance))
        return ends

    def car_corners(self, state) -> list[tuple[float, float]]:
        """The car's corners (front-left, front-right, back-right, back-left) rotated by the heading."""
        x, y, theta = float(state[0]), float(state[1]), math.radians(float(state[2]))
        w, h = self.arena.car
        fx, fy = -math.sin(theta), -math.cos(theta)   # forward, as the kernel moves
        rx, ry = math.cos(theta), -math.sin(theta)    # to the car's right (y grows downwards)
        corners = []
        for along, across in ((1, -1), (1, 1), (-1, 1), (-1, -1)):
            corners.append((x + along * h / 2 * fx + across * w / 2 * rx,
                            y + along * h / 2 * fy + across * w / 2 * ry))
        return corners

    def frame_surface(self, state) -> pygame.Surface:
        """The frame of ``state`` (``[x, y, heading_deg]``) as a pygame surface."""
        surf = self._static.copy()
        x, y = float(state[0]), float(state[1])
        for end_x, end_y, distance in self.ray_ends(state):
            colour = ray_colour(distance)
            pygame.draw.line(surf, colour, (x, y), (end_x, end_y), RAY_WIDTH)
            pygame.draw.circle(surf, colour, (end_x, end_y), RAY_DOT_RADIUS)

        body = self.car_corners(state)
        gfxdraw.filled_polygon(surf, body, CAR)
        gfxdraw.aapolygon(surf, body, CAR_OUTLINE)
        # The front: an arrow from the centre to the middle of the front edge.
        theta = math.radians(float(state[2]))
        fx, fy = -math.sin(theta), -math.cos(theta)
        rx, ry = math.cos(theta), -math.sin(theta)
        w, h = self.arena.car
        tip = (x + 0.45 * h * fx, y + 0.45 * h * fy)
        base = (x - 0.05 * h * fx, y - 0.05 * h * fy)
        half = 0.25 * w
        arrow = [tip, (base[0] + half * rx, base[1] + half * ry), (base[0] - half * rx, base[1] - half * ry)]
        gfxdraw.filled_polygon(surf, arrow, CAR_FRONT)
        gfxdraw.aapolygon(surf, arrow, CAR_FRONT)
        return surf
