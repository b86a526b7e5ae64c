"""The rendering half of tdlab's Gymnasium environments, written once.

An environment mixes in :class:`RenderedEnv`, keeps its state in
``self.state`` and says how to build its renderer in ``make_renderer()``
(imported lazily, so pygame loads only when something is drawn).
"""

from __future__ import annotations

import gymnasium as gym


class RenderedEnv:
    """``render()`` and ``close()`` for an env whose renderer draws ``self.state``."""

    _renderer = None

    def set_render_mode(self, render_mode: str | None) -> None:
        """Accept one of ``metadata["render_modes"]`` (or None) and remember it."""
        modes = self.metadata["render_modes"]
        if render_mode is not None and render_mode not in modes:
            raise ValueError(f"render_mode must be one of {modes} (got {render_mode!r})")
        self.render_mode = render_mode

    def make_renderer(self):  # pragma: no cover - every environment defines it
        raise TypeError(f"{type(self).__name__} must define make_renderer()")

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        if self._renderer is None:
            self._renderer = self.make_renderer()
        return self._renderer.draw(self.state)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
