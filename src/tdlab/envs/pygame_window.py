"""What every tdlab renderer shares: the two render modes and the pygame window.

A renderer subclasses :class:`SurfaceRenderer` and implements
``frame_surface(state)``; ``draw(state)`` then returns the frame as an
``(height, width, 3)`` ``uint8`` array (``rgb_array``, no display opened, so it
works headless) or shows it in a window that pumps its events and ticks at
``fps`` (``human``; ``SDL_VIDEODRIVER=dummy`` gives a headless one).

pygame is the ``render`` extra (``pip install 'tdlab[render]'``): importing
this module without it raises :class:`tdlab.extras.MissingExtra`, one line
that says so, and every renderer imports pygame through this module.
"""

from __future__ import annotations

import os
from abc import ABC, abstractmethod

import numpy as np

from tdlab.extras import DRAWING, import_optional

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")  # no banner on stdout when pygame is imported
pygame = import_optional("pygame", "pygame", "render", DRAWING)

RENDER_MODES = ("human", "rgb_array")


class SurfaceRenderer(ABC):
    """Base of the renderers: mode checks, the window, ``draw`` and ``close``."""

    caption = "tdlab"

    def __init__(self, width: int, height: int, render_mode: str = "rgb_array", fps: float = 30):
        if render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be one of {list(RENDER_MODES)} (got {render_mode!r})")
        self.width, self.height = int(width), int(height)
        self.render_mode = render_mode
        self.fps = fps
        self.screen = None
        self.clock = None

    def open_window(self) -> None:
        pygame.display.init()
        self.screen = pygame.display.set_mode((self.width, self.height))
        pygame.display.set_caption(self.caption)
        self.clock = pygame.time.Clock()

    @abstractmethod
    def frame_surface(self, state) -> pygame.Surface:
        """The frame of ``state`` as a pygame surface the size of the window."""

    def draw(self, state):
        """Draw ``state``: an ``(H, W, 3)`` uint8 array, or ``None`` in human mode."""
        surf = self.frame_surface(state)
        if self.render_mode == "rgb_array":
            return np.ascontiguousarray(np.transpose(pygame.surfarray.array3d(surf), (1, 0, 2)), dtype=np.uint8)
        if self.screen is None:  # closed (or not yet open): reopen, as Gymnasium's envs do after close()
            self.open_window()
        self.screen.blit(surf, (0, 0))
        pygame.event.pump()
        self.clock.tick(self.fps)
        pygame.display.flip()
        return None

    def close(self) -> None:
        """Close the window (human mode); nothing to release in rgb_array mode."""
        if self.screen is not None:
            pygame.display.quit()
            self.screen = None
            self.clock = None
