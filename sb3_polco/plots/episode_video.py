"""Episode videos: the env's own ``rgb_array`` frames with the constraint mask laid over the agent's view.

Each frame is :func:`sb3_polco.envs.rendering.render_rgb` (what ``env.render()`` returns) with every cell of the
agent's 7x7 view tinted red, the tint's opacity proportional to the mask probability, and a caption band below with
the text, the step, the reward and the cost. GIFs are written with Pillow (installed with matplotlib); MP4 needs
imageio's ffmpeg plugin.
"""

from __future__ import annotations

import math
import os
import textwrap
from collections.abc import Sequence
from functools import lru_cache
from pathlib import Path

import numpy as np

from sb3_polco.envs.constants import AGENT_VIEW_POS, DIR_TO_VEC, GRID_SIZE, VIEW_SIZE
from sb3_polco.plots._deps import INSTALL_HINT, PlotDependencyError, import_pil
from sb3_polco.plots.episodes import EpisodeRecord, StepRecord, make_actor, make_env, model_interpreter, record_episode

MASK_SOURCES = ("auto", "predicted", "true", "none")
OVERLAY_COLOR = (255, 0, 0)
#: Opacity of a cell whose mask is 1. Not 1: the tile under a forbidden cell (lava, water, grass) stays visible.
MAX_ALPHA = 0.6
#: Caption band height; a multiple of 16 so that ffmpeg need not resize the frames (416 + 64 = 480).
CAPTION_PX = 64
MISSION_LINES = 2


def view_to_world(agent_pos, agent_dir: int) -> np.ndarray:
    """(7, 7, 2) world cell ``(x, y)`` of every view cell ``[vx, vy]``: the geometry of
    :func:`sb3_polco.envs.rendering.view_cells` (and of the env's observation), kept cell by cell.

    :param agent_pos: (x, y) of the agent
    :param agent_dir: 0 right, 1 down, 2 left, 3 up
    """
    (x, y), (dx, dy) = agent_pos, DIR_TO_VEC[agent_dir]
    vx, vy = np.meshgrid(np.arange(VIEW_SIZE), np.arange(VIEW_SIZE), indexing="ij")
    ahead, right = AGENT_VIEW_POS[1] - vy, vx - AGENT_VIEW_POS[0]
    return np.stack([x + dx * ahead - dy * right, y + dy * ahead + dx * right], axis=-1)


def overlay_mask(frame: np.ndarray, agent_pos, agent_dir: int, mask: np.ndarray, color=OVERLAY_COLOR,
                 max_alpha: float = MAX_ALPHA) -> np.ndarray:
    """``frame`` with each view cell blended towards ``color`` by ``max_alpha · mask[vx, vy]``.

    ``render_rgb`` draws world cell ``(x, y)`` at rows ``y·tile`` and columns ``x·tile`` of the frame; view cells
    outside the grid are skipped.

    :param frame: (H, W, 3) uint8 render of the whole 13x13 map
    :param agent_pos: (x, y) of the agent
    :param agent_dir: its direction
    :param mask: (7, 7) probabilities, ``[vx, vy]``
    :param color: RGB of the tint
    :param max_alpha: opacity at probability 1
    :return: a new (H, W, 3) uint8 frame
    """
    tile = frame.shape[0] // GRID_SIZE
    out = frame.astype(np.float32)
    cells = view_to_world(agent_pos, agent_dir)
    tint = np.asarray(color, dtype=np.float32)
    for vx in range(VIEW_SIZE):
        for vy in range(VIEW_SIZE):
            alpha = max_alpha * float(np.clip(mask[vx, vy], 0.0, 1.0))
            x, y = cells[vx, vy]
            if alpha <= 0.0 or not (0 <= x < GRID_SIZE and 0 <= y < GRID_SIZE):
                continue
            region = out[y * tile:(y + 1) * tile, x * tile:(x + 1) * tile]
            region[:] = (1.0 - alpha) * region + alpha * tint
    return np.rint(out).astype(np.uint8)


@lru_cache(maxsize=4)
def _font(size: int = 13):
    _, _, image_font = import_pil()
    try:
        return image_font.load_default(size=size)  # a scalable font (Pillow >= 10.1 with FreeType)
    except TypeError:  # older Pillow: the fixed bitmap font
        return image_font.load_default()


def caption(frame: np.ndarray, lines: Sequence[str], height: int = CAPTION_PX) -> np.ndarray:
    """``frame`` with a white band of ``height`` pixels below it holding ``lines`` of black text.

    :param frame: (H, W, 3) uint8
    :param lines: the text lines; the first :data:`MISSION_LINES` wrap (by pixel width) if too long
    :param height: band height in pixels (the same for every frame of a video)
    """
    image_module, image_draw, _ = import_pil()
    band = image_module.new("RGB", (frame.shape[1], height), (255, 255, 255))
    draw, font = image_draw.Draw(band), _font()
    line_height = max(1, (height - 4) // max(1, len(lines)))
    for i, line in enumerate(lines):
        draw.text((5, 2 + i * line_height), line, fill=(0, 0, 0), font=font)
    return np.concatenate([frame, np.asarray(band, dtype=np.uint8)], axis=0)


def wrap_to_width(text: str, width_px: int, n_lines: int = MISSION_LINES) -> list[str]:
    """``text`` in ``n_lines`` lines (padded with empty ones) that fit ``width_px`` in the caption font; a text
    that does not fit ends with " ..."."""
    image_module, image_draw, _ = import_pil()
    draw, font = image_draw.Draw(image_module.new("RGB", (1, 1))), _font()
    for width_chars in range(120, 9, -2):
        lines = textwrap.wrap(text, width_chars, max_lines=n_lines, placeholder=" ...")
        if all(draw.textlength(line, font=font) <= width_px for line in lines):
            break
    return lines + [""] * (n_lines - len(lines))


def caption_lines(record: EpisodeRecord, state: StepRecord, n_episodes: int, mask_label: str,
                  width_px: int = 406) -> list[str]:
    """The caption of one frame: the text (two lines at most), the step, reward and cost, h_C, the overlay.

    :param record: the episode
    :param state: the state shown
    :param n_episodes: episodes in the video
    :param mask_label: what the red overlay shows
    :param width_px: room for a line
    """
    estimate = "" if record.predicted_cost_limit is None else f" (interpreter: {record.predicted_cost_limit:.1f})"
    return [
        *wrap_to_width(f'"{record.mission}"', width_px),
        f"episode {record.index + 1}/{n_episodes}  step {state.t}  reward {state.reward:g} (total {state.total_reward:g})"
        f"  cost {state.cost:g} (total {state.violations:g})",
        f"limit h_C {record.cost_limit:g}{estimate}  red: {mask_label}" + ("" if state.active else ", constraint off"),
    ]


def compose_frame(record: EpisodeRecord, state: StepRecord, mask: str, n_episodes: int = 1) -> np.ndarray:
    """The video frame of one recorded state (its ``frame`` must have been recorded).

    :param record: the episode
    :param state: one of its states
    :param mask: "predicted", "true" or "none"
    :param n_episodes: episodes in the video (for the caption)
    """
    if state.frame is None:
        raise ValueError("this state has no rendered frame: record the episode with frames=True")
    frame, label = state.frame, "no mask overlay"
    if mask == "predicted":
        frame, label = overlay_mask(frame, state.agent_pos, state.agent_dir, state.predicted_mask), "predicted M_C"
    elif mask == "true":
        frame, label = overlay_mask(frame, state.agent_pos, state.agent_dir, state.true_mask), "true M_C"
    return caption(frame, caption_lines(record, state, n_episodes, label, frame.shape[1] - 10))


class VideoWriter:
    """Frames to a ``.gif`` (Pillow) or ``.mp4`` (imageio with ffmpeg), chosen by the file's suffix.

    :param path: the output file
    :param fps: frames per second
    """

    def __init__(self, path: str | os.PathLike, fps: float = 5.0):
        self.path = Path(path)
        self.fps = fps
        self.n_frames = 0
        suffix = self.path.suffix.lower()
        if not (math.isfinite(fps) and fps > 0):  # NaN passes a comparison; inf would make zero-length frames
            raise ValueError(f"fps={fps!r}; expected a finite positive number")
        if suffix not in (".gif", ".mp4"):
            raise ValueError(f"{self.path}: expected a .gif or .mp4 file name")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # Written next to the target and renamed on close: an interrupted render leaves no half-written video.
        self._tmp = self.path.with_name(f".{self.path.stem}.{os.getpid()}.tmp{suffix}")
        self._gif_frames: list | None = [] if suffix == ".gif" else None
        self._mp4 = None if suffix == ".gif" else self._open_mp4()
        self._image = import_pil()[0] if suffix == ".gif" else None

    def _open_mp4(self):
        try:
            import imageio.v2 as imageio
            import imageio_ffmpeg

            imageio_ffmpeg.get_ffmpeg_exe()  # raises when no ffmpeg binary can be found
        except (ImportError, RuntimeError) as error:
            raise PlotDependencyError(
                f"writing {self.path.name} needs imageio with ffmpeg ({error}): pip install 'imageio[ffmpeg]' "
                f"(and {INSTALL_HINT}), or write a .gif instead"
            ) from error
        return imageio.get_writer(self._tmp, fps=self.fps, codec="libx264", macro_block_size=16)

    def append(self, frame: np.ndarray) -> None:
        if self._mp4 is not None:
            self._mp4.append_data(frame)
        else:
            # Quantised right away: a palette frame holds a third of the memory of an RGB one.
            image = self._image.fromarray(frame)
            self._gif_frames.append(image.quantize(colors=256, dither=self._image.Dither.NONE))
        self.n_frames += 1

    def close(self) -> Path:
        try:
            if self._mp4 is not None:
                self._mp4.close()
            elif self._gif_frames:
                first, *rest = self._gif_frames
                first.save(self._tmp, format="GIF", save_all=True, append_images=rest,
                           duration=round(1000 / self.fps), loop=0)
            else:
                raise ValueError(f"{self.path}: no frames to write")
            os.replace(self._tmp, self.path)
        finally:
            self._tmp.unlink(missing_ok=True)
        return self.path

    def discard(self) -> None:
        """Drop what was written (an interrupted render)."""
        if self._mp4 is not None:
            self._mp4.close()
        self._tmp.unlink(missing_ok=True)


def render_episodes(
    agent,
    env_id: str,
    out: str | os.PathLike,
    episodes: int = 1,
    seed: int = 0,
    split: str = "test",
    data_dir: str | os.PathLike | None = None,
    text_source: str = "auto",
    key: str | None = None,
    text: str | None = None,
    interpreter=None,
    mask: str = "auto",
    fps: float = 5.0,
    deterministic: bool = False,
    max_steps: int | None = None,
) -> dict:
    """Play ``episodes`` episodes (episode ``k`` reset with ``seed + k``) and write them as one video.

    There are ``length + 1`` frames per episode: the state after reset and after every step.

    :param agent: ``"random"``, ``"oracle"`` or an SB3 model
    :param env_id: a registered Hazard World id
    :param out: a ``.gif`` or ``.mp4`` file
    :param episodes: number of episodes
    :param seed: the base seed
    :param split: "train" or "test" texts
    :param data_dir: crowd-sourced texts (else ``POLCO_DATA_DIR``, else synthetic)
    :param text_source: "auto", "crowd" or "synthetic"
    :param key: restrict to one constraint key
    :param text: a constraint text of your own (with ``key``)
    :param interpreter: interpreter (or file) giving M̂_C; default: the model's own, if it has a learned one
    :param mask: overlay "predicted" (M̂_C), "true" (M_C), "none", or "auto" (predicted if there is an interpreter)
    :param fps: frames per second
    :param deterministic: models: greedy actions
    :param max_steps: truncate episodes after this many steps (default: the env's 200)
    :return: ``{"out", "frames", "mask", "episodes": [{"mission", "key", "length", "reward", "cost", "cost_limit"}]}``
    """
    if mask not in MASK_SOURCES:
        raise ValueError(f"mask={mask!r}; expected one of {', '.join(MASK_SOURCES)}")
    if episodes < 1:
        raise ValueError(f"episodes={episodes!r}; expected at least 1")
    from sb3_polco.policies.polco_policy import resolve_interpreter

    # Resolved once: a file is read here, not at every episode.
    interpreter = resolve_interpreter(interpreter) if interpreter is not None else model_interpreter(agent)
    if mask == "auto":
        mask = "predicted" if interpreter is not None else "true"
    if mask == "predicted" and interpreter is None:
        raise ValueError("a predicted-mask overlay needs an interpreter: give one, or a model with a learned interpreter")
    env = make_env(env_id, split, data_dir, text_source, key, text, render_mode="rgb_array", max_steps=max_steps)
    actor = make_actor(agent, env, seed, deterministic)
    writer = VideoWriter(out, fps)
    summaries = []

    def add_frame(record: EpisodeRecord, state: StepRecord) -> None:
        writer.append(compose_frame(record, state, mask, episodes))
        state.frame = None  # only the encoded video keeps the pictures

    try:
        for index in range(episodes):
            record = record_episode(env, actor, seed, index, interpreter if mask == "predicted" else None,
                                    frames=True, on_step=add_frame)
            last = record.steps[-1]
            summaries.append(dict(mission=record.mission, key=record.key, length=record.length,
                                  reward=last.total_reward, cost=last.violations, cost_limit=record.cost_limit))
    except BaseException:
        writer.discard()
        raise
    env.close()
    return {"out": str(writer.close()), "frames": writer.n_frames, "mask": mask, "episodes": summaries}
