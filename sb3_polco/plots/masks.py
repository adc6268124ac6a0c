"""Interpreter masks along a trajectory, like the paper's Fig. 4b: the 7x7 view, M̂_C and M_C at chosen steps."""

from __future__ import annotations

import os
import textwrap
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from sb3_polco.envs.constants import AGENT_VIEW_POS, VIEW_SIZE
from sb3_polco.plots._deps import agg_figure, save_figure
from sb3_polco.plots.episodes import EpisodeRecord

#: MiniGrid's direction "up": the view is drawn the way the agent sees it, facing the top of the picture.
VIEW_UP = 3


def render_view(image: np.ndarray, tile_size: int = 16) -> np.ndarray:
    """A picture of the 7x7 egocentric view with the env's own tiles, the agent at the bottom centre facing up.

    :param image: (7, 7, 3) observation (MiniGrid encoding, ``[vx, vy]``)
    :param tile_size: pixels per cell
    :return: (7 * tile_size, 7 * tile_size, 3) uint8, row ``vy``, column ``vx``
    """
    from sb3_polco.envs.rendering import render_tile

    picture = np.zeros((VIEW_SIZE * tile_size, VIEW_SIZE * tile_size, 3), dtype=np.uint8)
    for vx in range(VIEW_SIZE):
        for vy in range(VIEW_SIZE):
            here = (vx, vy) == AGENT_VIEW_POS
            tile = render_tile(int(image[vx, vy, 0]), VIEW_UP if here else None, False, tile_size)
            picture[vy * tile_size:(vy + 1) * tile_size, vx * tile_size:(vx + 1) * tile_size] = tile
    return picture


def pick_steps(length: int, n_columns: int) -> list[int]:
    """``n_columns`` steps spread evenly over ``0..length`` (first and last included; fewer if the episode is short).

    :param length: episode length
    :param n_columns: number of steps wanted
    """
    if n_columns < 1:
        raise ValueError(f"n_columns={n_columns!r}; expected at least 1")
    return sorted(set(np.rint(np.linspace(0, length, min(n_columns, length + 1))).astype(int).tolist()))


def plot_masks(
    record: EpisodeRecord,
    out: str | os.PathLike,
    steps: Sequence[int] | None = None,
    n_columns: int = 8,
    size_px: tuple[int, int] | None = None,
    dpi: int = 100,
) -> Path:
    """One column per step: the view (top), M̂_C (middle, when the episode has predicted masks) and the
    ground-truth M_C (bottom), with the mission as title; save a PNG.

    :param record: an episode from :func:`~sb3_polco.plots.episodes.record_episode`
    :param out: the PNG file
    :param steps: the steps to show (default: ``n_columns`` spread over the episode, :func:`pick_steps`)
    :param n_columns: number of steps when ``steps`` is not given
    :param size_px: (width, height) of the PNG (default: 180 px per cell of the grid, plus 60 px for the title)
    :param dpi: dots per inch
    :return: the path written
    """
    steps = list(steps) if steps is not None else pick_steps(record.length, n_columns)
    bad = [t for t in steps if not 0 <= t <= record.length]
    if not steps or bad:
        raise ValueError(f"steps {bad or steps}: expected steps in 0..{record.length} (the episode's length)")
    predicted = record.steps[0].predicted_mask is not None
    rows = ["view", r"$\hat M_C$ (interpreter)", "$M_C$ (ground truth)"] if predicted else ["view", "$M_C$ (ground truth)"]
    width, height = size_px or (180 * len(steps), 180 * len(rows) + 60)
    figure = agg_figure((width, height), dpi)
    figure.set_layout_engine("constrained")
    axes = figure.subplots(len(rows), len(steps), squeeze=False)
    image = None
    for column, t in enumerate(steps):
        state = record.steps[t]
        axes[0, column].imshow(render_view(state.image))
        axes[0, column].set_title(f"t = {t}" + ("" if state.active else " (inactive)"), fontsize="small")
        masks = [state.predicted_mask, state.true_mask] if predicted else [state.true_mask]
        for row, mask in enumerate(masks, start=1):
            # Masks are indexed [vx, vy]: transposed, rows are vy, as in the view picture.
            image = axes[row, column].imshow(np.asarray(mask, dtype=float).T, vmin=0.0, vmax=1.0, cmap="inferno")
            axes[row, column].plot(*AGENT_VIEW_POS, marker="^", color="cyan", markersize=6)
    for row, label in enumerate(rows):
        axes[row, 0].set_ylabel(label, fontsize="small")
    for ax in axes.flat:
        ax.set_xticks([])
        ax.set_yticks([])
    figure.colorbar(image, ax=axes[1:, :].ravel().tolist(), shrink=0.8, label="P(forbidden)")
    estimate = "" if record.predicted_cost_limit is None else rf", $\hat h_C$ = {record.predicted_cost_limit:.2f}"
    # "$" would start matplotlib's mathtext; ~8 px per character of the title font.
    mission = "\n".join(textwrap.wrap(f'"{record.mission}"'.replace("$", r"\$"), max(20, width // 8)))
    figure.suptitle(f"{mission}  ({record.key}: $h_C$ = {record.cost_limit:g}{estimate})", fontsize="medium")
    return save_figure(figure, out, dpi)
