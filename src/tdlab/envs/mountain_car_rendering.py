"""Drawing the mountain car with pygame, for ``tdlab/MountainCarHills-v0``.

What: :class:`MountainCarRenderer` draws one frame of the car on its terrain in
the style of Gymnasium's ``MountainCar-v0`` renderer — a black terrain
polyline, a black car body with two grey wheels, and a yellow goal flag — on a
white 600 × 400 canvas.  ``rgb_array`` mode returns the frame as an
``(height, width, 3)`` ``uint8`` array; ``human`` mode shows it in a window,
pumps the window's events and ticks at ``fps``.

Why not reuse Gymnasium's renderer: it hard-codes the sine valley
``0.45 sin(3x) + 0.55`` and a vertical scale that only fits heights up to 1.
Here the terrain is whatever the kernel's parameter block says, so

- the polyline samples :func:`tdlab.envs.terrain.height` over
  ``[min_position, max_position]`` (computed once: the terrain never changes);
- one world unit is ``width / (max_position − min_position)`` pixels in both
  directions, unless the tallest point would not fit: then the vertical scale
  shrinks so that the highest hill, the car and the flag stay on the canvas
  (hills may be taller than 1);
- the car is tilted along the *drawn* slope, ``atan(h'(x) · sy / sx)``, so it
  sits flat on the line even when the vertical scale is squeezed.  (Gymnasium
  tilts by ``cos(3x)`` radians, which is close to, but not exactly, the angle
  of the standard valley's slope.)

``rgb_array`` never opens a display, so it works headless without any SDL
driver; ``human`` needs a display (``SDL_VIDEODRIVER=dummy`` for a headless
one, as the tests do).
"""

from __future__ import annotations

import math

import numpy as np

from tdlab.envs import mountain_car as mc
from tdlab.envs import terrain
from tdlab.envs.pygame_window import SurfaceRenderer, pygame  # pygame, or the render extra's message
from pygame import gfxdraw  # after pygame_window has checked that pygame is installed

WIDTH, HEIGHT = 600, 400
CAR_WIDTH, CAR_HEIGHT = 40, 20
CLEARANCE = 10          # pixels between the terrain and the car's underside (Gymnasium's value)
FLAG_HEIGHT = 50        # pole height in pixels (Gymnasium's value)
BOTTOM_MARGIN = 10      # pixels below height 0, so a terrain at height 0 is not lost on the edge
TOP_MARGIN = 60         # pixels kept above the highest point: room for the flag (50) or the car (30)
WHITE, BLACK, GREY, YELLOW = (255, 255, 255), (0, 0, 0), (128, 128, 128), (204, 204, 0)


class MountainCarRenderer(SurfaceRenderer):
    """Draws the car on the terrain of a mountain-car parameter vector (see :func:`mountain_car.make_params`).

    ``draw(state)`` returns the frame (``rgb_array``) or shows it (``human``,
    returns ``None``); ``close()`` releases the window.
    """

    caption = "tdlab — mountain car"

    def __init__(self, params, render_mode: str = "rgb_array", fps: float = 30, width: int = WIDTH,
                 height: int = HEIGHT):
        super().__init__(width, height, render_mode, fps)
        self.params = np.asarray(params, dtype=np.float64).copy()
        self.block = np.ascontiguousarray(self.params[mc.P_TERRAIN:mc.P_POTENTIAL])
        self.min_position = float(self.params[mc.P_MIN_POSITION])
        self.max_position = float(self.params[mc.P_MAX_POSITION])
        self.goal_position = float(self.params[mc.P_GOAL_POSITION])

        xs = np.linspace(self.min_position, self.max_position, max(100, self.width // 2))
        hs = np.array([terrain.height(self.block, x) for x in xs])
        top = max(float(hs.max()), self._h(self.goal_position))
        self.sx = self.width / (self.max_position - self.min_position)
        room = self.height - BOTTOM_MARGIN - TOP_MARGIN
        self.sy = min(self.sx, room / top) if top > 0 else self.sx
        # Pixel coordinates with y up; the finished surface is flipped, as in Gymnasium.
        self._terrain_points = [(self._px(x), self._py(h)) for x, h in zip(xs, hs)]

        if render_mode == "human":
            self.open_window()

    # world → pixels (y up)
    def _h(self, x: float) -> float:
        return float(terrain.height(self.block, x))

    def _px(self, x: float) -> float:
        return (x - self.min_position) * self.sx

    def _py(self, h: float) -> float:
        return BOTTOM_MARGIN + h * self.sy

    def angle(self, position: float) -> float:
        """The car's tilt in radians: the angle of the terrain as drawn at ``position``."""
        slope = terrain.slope_factor(self.block, position) * terrain.SLOPE_SCALE  # h'(x)
        return math.atan(slope * self.sy / self.sx)

    def frame_surface(self, state) -> pygame.Surface:
        """The frame as a pygame surface (already flipped so that up is up)."""
        surf = pygame.Surface((self.width, self.height))
        surf.fill(WHITE)
        pygame.draw.aalines(surf, BLACK, False, self._terrain_points)

        pos = float(state[0])
        angle = self.angle(pos)
        base_x, base_y = self._px(pos), CLEARANCE + self._py(self._h(pos))
        l, r, t, b = -CAR_WIDTH / 2, CAR_WIDTH / 2, CAR_HEIGHT, 0
        body = []
        for corner in ((l, b), (l, t), (r, t), (r, b)):
            c = pygame.math.Vector2(corner).rotate_rad(angle)
            body.append((c[0] + base_x, c[1] + base_y))
        gfxdraw.aapolygon(surf, body, BLACK)
        gfxdraw.filled_polygon(surf, body, BLACK)
        radius = int(CAR_HEIGHT / 2.5)
        for offset in ((CAR_WIDTH / 4, 0), (-CAR_WIDTH / 4, 0)):
            c = pygame.math.Vector2(offset).rotate_rad(angle)
            wx, wy = int(c[0] + base_x), int(c[1] + base_y)
            gfxdraw.aacircle(surf, wx, wy, radius, GREY)
            gfxdraw.filled_circle(surf, wx, wy, radius, GREY)

        flag_x = int(self._px(self.goal_position))
        flag_y1 = int(self._py(self._h(self.goal_position)))
        flag_y2 = flag_y1 + FLAG_HEIGHT
        gfxdraw.vline(surf, flag_x, flag_y1, flag_y2, BLACK)
        pennant = [(flag_x, flag_y2), (flag_x, flag_y2 - 10), (flag_x + 25, flag_y2 - 5)]
        gfxdraw.aapolygon(surf, pennant, YELLOW)
        gfxdraw.filled_polygon(surf, pennant, YELLOW)
        return pygame.transform.flip(surf, False, True)
