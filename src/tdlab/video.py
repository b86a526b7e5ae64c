"""Videos of a trained agent: record greedy episodes and write them as GIF or MP4.

>>> from tdlab.agent import load_agent
>>> from tdlab.video import record_episodes, write_video
>>> agent = load_agent("runs/mountaincar", 3)
>>> episodes = record_episodes(agent, n_episodes=2, seed=0)
>>> write_video([f for e in episodes for f in e.frames], "car.gif", fps=30)

Frame convention: an episode of ``T`` steps gives ``T + 1`` frames — the frame
after ``reset`` and one after each of the ``T`` steps (the last one shows the
state that terminated or truncated the episode).  Episodes follow each other
with nothing in between, so ``N`` episodes give ``Σ (T_i + 1)`` frames.
Episode ``i`` (from 0) resets with seed ``seed + i``.

Each recorded frame carries a small caption (``episode 2/3  step 17``) in its
top-left corner.  Besides telling the viewer where they are, it keeps every
frame distinct from its predecessor: Pillow's GIF writer merges consecutive
identical frames into one longer frame, which would otherwise break the
one-frame-per-step count whenever the car sits still.

The file's format follows its extension (:data:`FORMATS`): ``.gif`` is written
by Pillow (one palette per frame, loop forever), ``.mp4`` by imageio-ffmpeg
(H.264, yuv420p; odd widths or heights are padded by one white pixel).  Drawing
the frames needs pygame and ``.mp4`` needs imageio-ffmpeg, the ``render``
extra: without them :class:`tdlab.extras.MissingExtra` says so in one line
(``pip install 'tdlab[render]'``) and no file is left behind.  Frames
are streamed into a temporary file next to the target, which is renamed onto
the target only when the video is complete, so an error or Ctrl-C never leaves
a half-written file behind.
"""

from __future__ import annotations

import contextlib
import functools
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable

import numpy as np

from tdlab.errors import UserError
from tdlab.extras import DRAWING, MP4, MissingExtra, import_optional

#: Supported extensions → format name.
FORMATS = {".gif": "GIF", ".mp4": "MP4"}
#: GIF frame delays are whole centiseconds, and viewers slow down delays below 20 ms.
GIF_MAX_FPS = 50.0


def video_format(path: str | Path) -> str:
    """``'GIF'`` or ``'MP4'`` from the extension of ``path``; a UserError naming it otherwise."""
    path = Path(path)
    extension = path.suffix.lower()
    if extension not in FORMATS:
        shown = repr(extension) if extension else "no extension"
        raise UserError(f"--out {path}: unsupported video extension {shown} (use {' or '.join(FORMATS)})")
    if path.is_dir():
        raise UserError(f"--out {path}: is a folder; give a file name ending in {' or '.join(FORMATS)}")
    return FORMATS[extension]


def check_fps(fps: float, path: str | Path | None = None) -> float:
    """``fps`` as a float if it is usable for ``path``'s format; a UserError naming it otherwise."""
    if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not math.isfinite(fps) or fps <= 0:
        raise UserError(f"--fps: needs a positive number of frames per second (got {fps!r})")
    if path is not None and video_format(path) == "GIF" and fps > GIF_MAX_FPS:
        raise UserError(f"--fps: {fps:g} is too fast for a GIF (frame delays are whole centiseconds and "
                        f"viewers slow down those under 20 ms); use at most {GIF_MAX_FPS:g} or an .mp4")
    return float(fps)


def require_encoder(path: str | Path) -> None:
    """:class:`MissingExtra` unless ``path``'s format can be written here (an .mp4 needs imageio-ffmpeg)."""
    if video_format(path) == "MP4":
        import_optional("imageio_ffmpeg", "imageio-ffmpeg", "render", MP4)


@contextlib.contextmanager
def render_extra_named():
    """Gymnasium's own renderers, missing pygame, say ``pip install "gymnasium[classic-control]"``: name tdlab's extra."""
    import gymnasium as gym

    try:
        yield
    except gym.error.DependencyNotInstalled as exc:
        if "pygame" not in str(exc):
            raise
        raise MissingExtra("pygame", "render", DRAWING) from None


class VideoWriter:
    """Stream frames into a GIF or MP4; the file appears only when :meth:`close` succeeds.

    Use as a context manager: on an exception the temporary file is removed
    and the target is left untouched.
    """

    def __init__(self, path: str | Path, fps: float):
        self.path = Path(path)
        self.format = video_format(self.path)
        self.fps = check_fps(fps, self.path)
        require_encoder(self.path)
        self.n_frames = 0
        self._shape: tuple[int, ...] | None = None
        self._gif_frames: list = []
        self._gif_durations: list[int] = []
        self._ffmpeg = None
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=self.path.parent, prefix=f".{self.path.stem}.", suffix=f".part{self.path.suffix}")
        os.close(fd)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; the video gets the usual permissions
        self._tmp = Path(tmp)

    def append(self, frame) -> None:
        """Add one ``(H, W, 3)`` uint8 frame (every frame must have the first one's size)."""
        frame = np.asarray(frame)
        if frame.ndim != 3 or frame.shape[2] != 3:
            raise ValueError(f"a video frame must be an (H, W, 3) array (got shape {frame.shape})")
        frame = np.ascontiguousarray(frame, dtype=np.uint8)
        if self._shape is None:
            self._shape = frame.shape
            if self.format == "MP4":
                self._open_ffmpeg()
        elif frame.shape != self._shape:
            raise ValueError(f"frame {self.n_frames} is {frame.shape}, the first frame was {self._shape}")
        if self.format == "GIF":
            from PIL import Image

            # What Pillow's GIF writer would do to an RGB frame anyway, done now to hold 1 byte per pixel.
            self._gif_frames.append(Image.fromarray(frame, "RGB").convert("P", palette=Image.Palette.ADAPTIVE))
            # Delays in whole centiseconds, spread so that frame k starts at round(k / fps) on average.
            start = round(self.n_frames * 100 / self.fps)
            end = round((self.n_frames + 1) * 100 / self.fps)
            self._gif_durations.append(10 * max(end - start, 1))
        else:
            self._ffmpeg.send(_pad_even(frame).tobytes())
        self.n_frames += 1

    def _open_ffmpeg(self) -> None:
        import imageio_ffmpeg

        h, w = _pad_even(np.zeros(self._shape, np.uint8)).shape[:2]
        self._ffmpeg = imageio_ffmpeg.write_frames(
            str(self._tmp), (w, h), fps=self.fps, codec="libx264", pix_fmt_out="yuv420p", quality=7,
            macro_block_size=1, ffmpeg_log_level="error", output_params=["-movflags", "+faststart"])
        self._ffmpeg.send(None)  # start the encoder

    def close(self) -> Path:
        """Finish the file and move it onto the target path; return the path."""
        if self.n_frames == 0:
            self.abort()
            raise ValueError(f"{self.path}: no frames to write")
        try:
            if self.format == "GIF":
                first, *rest = self._gif_frames
                first.save(self._tmp, format="GIF", save_all=True, append_images=rest,
                           duration=self._gif_durations, loop=0)
                self._gif_frames.clear()
            else:
                self._ffmpeg.close()
                self._ffmpeg = None
            os.replace(self._tmp, self.path)
        except BaseException:
            self.abort()
            raise
        return self.path

    def abort(self) -> None:
        """Drop everything written so far (the target path is not touched)."""
        if self._ffmpeg is not None:
            try:
                self._ffmpeg.close()
            except Exception:  # pragma: no cover - the encoder may already be gone
                pass
            self._ffmpeg = None
        self._gif_frames.clear()
        self._tmp.unlink(missing_ok=True)

    def __enter__(self) -> "VideoWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _pad_even(frame: np.ndarray) -> np.ndarray:
    """yuv420p needs even sides: pad an odd width or height with one white column or row."""
    h, w = frame.shape[:2]
    if h % 2 == 0 and w % 2 == 0:
        return frame
    return np.pad(frame, ((0, h % 2), (0, w % 2), (0, 0)), constant_values=255)


def write_video(frames: Iterable, path: str | Path, fps: float) -> Path:
    """Write ``frames`` (``(H, W, 3)`` uint8 arrays) to ``path``, GIF or MP4 by its extension.

    Raises :class:`UserError` for an unsupported extension or frame rate before
    anything is written; the file appears only once it is complete.
    """
    with VideoWriter(path, fps) as writer:
        for frame in frames:
            writer.append(frame)
    return writer.path


def render_modes(agent) -> list[str]:
    """The render modes the agent's environment declares (``metadata['render_modes']``)."""
    env = agent.make_env(render_mode=None)
    try:
        return list(env.metadata.get("render_modes", []) or [])
    finally:
        env.close()


def require_render_mode(agent, mode: str) -> None:
    """A UserError naming the environment unless it can render in ``mode``.

    ``human`` is also accepted for an env with only ``rgb_array``: Gymnasium
    then shows the frames in a window of its own (``HumanRendering``).
    """
    modes = render_modes(agent)
    ok = mode in modes or (mode == "human" and "rgb_array" in modes)
    if not ok:
        declared = ", ".join(modes) if modes else "none"
        raise UserError(f"env.id {agent.study.env.id}: cannot render in {mode!r} mode "
                        f"(its render modes: {declared})")


@functools.lru_cache(maxsize=1)
def _caption_font():
    from PIL import ImageFont

    return ImageFont.load_default()


def caption(frame: np.ndarray, text: str) -> np.ndarray:
    """``frame`` with ``text`` written in its top-left corner (dark grey on a white box)."""
    from PIL import Image, ImageDraw

    image = Image.fromarray(np.ascontiguousarray(frame, dtype=np.uint8), "RGB")
    draw = ImageDraw.Draw(image)
    font = _caption_font()
    left, top, right, bottom = draw.textbbox((6, 4), text, font=font)
    draw.rectangle((left - 3, top - 2, right + 3, bottom + 2), fill=(255, 255, 255))
    draw.text((6, 4), text, fill=(60, 60, 60), font=font)
    return np.asarray(image)


@dataclass
class RecordedEpisode:
    """One greedy episode: its reset seed, return, steps, and its ``steps + 1`` frames (unless streamed)."""

    seed: int
    episode_return: float
    steps: int
    frames: list[np.ndarray] = field(default_factory=list)


def record_episodes(agent, n_episodes: int, seed: int = 0, *, on_frame: Callable[[np.ndarray], None] | None = None,
                    with_caption: bool = True) -> list[RecordedEpisode]:
    """Run ``n_episodes`` greedy episodes of ``agent`` in ``rgb_array`` mode and capture their frames.

    Episode ``i`` resets with seed ``seed + i`` and yields ``steps + 1`` frames
    (after reset, then after every step).  With ``on_frame`` each frame is
    handed over as it is drawn and not kept (``frames`` stays empty), so long
    videos need no memory; without it the frames are returned.
    """
    if isinstance(n_episodes, bool) or not isinstance(n_episodes, int) or n_episodes < 1:
        raise UserError(f"--episodes: needs a whole number ≥ 1 (got {n_episodes!r})")
    require_render_mode(agent, "rgb_array")
    env = agent.make_env(render_mode="rgb_array")
    episodes: list[RecordedEpisode] = []
    try:
        for i in range(n_episodes):
            record = RecordedEpisode(seed=seed + i, episode_return=0.0, steps=0)
            count = [0]

            def on_step(env, i=i, record=record, count=count):
                with render_extra_named():
                    frame = env.render()
                if frame is None:
                    raise UserError(f"env.id {agent.study.env.id}: render() returned no frame in 'rgb_array' mode")
                if with_caption:
                    frame = caption(frame, f"episode {i + 1}/{n_episodes}  step {count[0]}")
                count[0] += 1
                if on_frame is not None:
                    on_frame(frame)
                else:
                    record.frames.append(frame)

            record.episode_return, record.steps = agent.run_episode(env, seed=seed + i, on_step=on_step)
            episodes.append(record)
    finally:
        env.close()
    return episodes


def show_episodes(agent, n_episodes: int, seed: int = 0, fps: float | None = None) -> list[RecordedEpisode]:
    """Run the greedy episodes in a window (``human`` mode); the env draws and paces itself.

    ``fps`` overrides the env's ``metadata['render_fps']`` (the pace of every
    bundled renderer and of Gymnasium's classic-control ones).
    """
    require_render_mode(agent, "human")
    env = agent.make_env(render_mode="human")
    if fps is not None:
        base = env.unwrapped
        base.metadata = {**base.metadata, "render_fps": check_fps(fps)}
    episodes = []
    try:
        for i in range(n_episodes):
            with render_extra_named():  # human mode draws in reset and step
                G, T = agent.run_episode(env, seed=seed + i)
            episodes.append(RecordedEpisode(seed=seed + i, episode_return=G, steps=T))
    finally:
        env.close()
    return episodes
