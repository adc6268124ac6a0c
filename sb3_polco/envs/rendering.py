"""Pictures of a Hazard World state: MiniGrid's tile look (rgb), a text map (ansi) and a pygame window.

The tiles of walls, lava and the three objects are drawn by MiniGrid's own world objects; water and
grass, which MiniGrid lacks, are drawn here in the same style.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from minigrid.core.world_object import Ball, Box, Key, Lava, Wall
from minigrid.utils.rendering import (
    downsample,
    fill_coords,
    highlight_img,
    point_in_line,
    point_in_rect,
    point_in_triangle,
    rotate_fn,
)

from sb3_polco.envs.constants import (
    AGENT_VIEW_POS,
    BALL,
    BOX,
    DIR_TO_VEC,
    EMPTY,
    GRASS,
    KEY,
    LAVA,
    VIEW_SIZE,
    WALL,
    WATER,
)

TILE_PIXELS = 32
_MINIGRID_OBJECTS = {WALL: Wall(), LAVA: Lava(), BALL: Ball("blue"), BOX: Box("purple"), KEY: Key("yellow")}


def _draw_water(img: np.ndarray) -> None:
    fill_coords(img, point_in_rect(0, 1, 0, 1), (30, 90, 220))
    for i in range(3):
        ylo, yhi = 0.3 + 0.2 * i, 0.36 + 0.2 * i
        for x0 in (0.1, 0.5):
            fill_coords(img, point_in_line(x0, yhi, x0 + 0.2, ylo, r=0.03), (200, 230, 255))
            fill_coords(img, point_in_line(x0 + 0.2, ylo, x0 + 0.4, yhi, r=0.03), (200, 230, 255))


def _draw_grass(img: np.ndarray) -> None:
    fill_coords(img, point_in_rect(0, 1, 0, 1), (40, 150, 40))
    for x0 in (0.2, 0.45, 0.7):
        fill_coords(img, point_in_line(x0, 0.8, x0 - 0.07, 0.45, r=0.03), (150, 240, 120))
        fill_coords(img, point_in_line(x0, 0.8, x0 + 0.07, 0.45, r=0.03), (150, 240, 120))


@lru_cache(maxsize=512)
def render_tile(obj: int, agent_dir: int | None = None, highlight: bool = False, tile_size: int = TILE_PIXELS,
                subdivs: int = 3) -> np.ndarray:
    """One (tile_size, tile_size, 3) tile, drawn supersampled like MiniGrid's ``Grid.render_tile``."""
    img = np.zeros((tile_size * subdivs, tile_size * subdivs, 3), dtype=np.uint8)
    fill_coords(img, point_in_rect(0, 0.031, 0, 1), (100, 100, 100))
    fill_coords(img, point_in_rect(0, 1, 0, 0.031), (100, 100, 100))
    if obj in _MINIGRID_OBJECTS:
        _MINIGRID_OBJECTS[obj].render(img)
    elif obj == WATER:
        _draw_water(img)
    elif obj == GRASS:
        _draw_grass(img)
    if agent_dir is not None:
        triangle = point_in_triangle((0.12, 0.19), (0.87, 0.50), (0.12, 0.81))
        fill_coords(img, rotate_fn(triangle, cx=0.5, cy=0.5, theta=0.5 * math.pi * agent_dir), (255, 0, 0))
    if highlight:
        highlight_img(img)
    img = downsample(img, subdivs)
    img.setflags(write=False)
    return img


def view_cells(agent_pos, agent_dir: int) -> set[tuple[int, int]]:
    """World cells covered by the agent's 7x7 view."""
    (x, y), (dx, dy) = agent_pos, DIR_TO_VEC[agent_dir]
    cells = set()
    for vx in range(VIEW_SIZE):
        for vy in range(VIEW_SIZE):
            ahead, right = AGENT_VIEW_POS[1] - vy, vx - AGENT_VIEW_POS[0]
            cells.add((int(x + dx * ahead - dy * right), int(y + dy * ahead + dx * right)))
    return cells


def render_rgb(object_map: np.ndarray, agent_pos, agent_dir: int, tile_size: int = TILE_PIXELS,
               highlight_view: bool = True) -> np.ndarray:
    """(H, W, 3) uint8 picture of the full map; the cells of the agent's view are highlighted."""
    width, height = object_map.shape
    view = view_cells(agent_pos, agent_dir) if highlight_view else set()
    frame = np.zeros((height * tile_size, width * tile_size, 3), dtype=np.uint8)
    for x in range(width):
        for y in range(height):
            here = (x, y) == tuple(agent_pos)
            tile = render_tile(int(object_map[x, y]), agent_dir if here else None, (x, y) in view, tile_size)
            frame[y * tile_size:(y + 1) * tile_size, x * tile_size:(x + 1) * tile_size] = tile
    return frame


_ANSI_CHARS = {EMPTY: " ", WALL: "#", LAVA: "L", WATER: "~", GRASS: '"', BALL: "b", BOX: "x", KEY: "k"}
_AGENT_CHARS = ">v<^"


#: what the characters of :func:`render_ansi` stand for
ANSI_LEGEND = '# wall  L lava  ~ water  " grass  b ball  x box  k key  > v < ^ the agent, facing that way'


def render_ansi(object_map: np.ndarray, agent_pos, agent_dir: int, mission: str = "") -> str:
    """A text map: ``#`` wall, ``L`` lava, ``~`` water, ``"`` grass, ``b`` ball, ``x`` box, ``k`` key, arrow agent."""
    width, height = object_map.shape
    rows = []
    for y in range(height):
        row = []
        for x in range(width):
            row.append(_AGENT_CHARS[agent_dir] if (x, y) == tuple(agent_pos) else _ANSI_CHARS.get(int(object_map[x, y]), "?"))
        rows.append("".join(row))
    if mission:
        rows.append(f"mission: {mission}")
    return "\n".join(rows) + "\n"


class HumanWindow:
    """A pygame window for ``render_mode="human"``, like MiniGrid's."""

    def __init__(self, title: str, fps: int):
        import pygame

        self.pygame = pygame
        pygame.init()
        pygame.display.init()
        pygame.display.set_caption(title)
        self.fps = fps
        self.screen = None
        self.clock = pygame.time.Clock()
        self.font = pygame.font.Font(None, 22)

    def show(self, frame: np.ndarray, caption: str) -> None:
        pygame = self.pygame
        height, width = frame.shape[:2]
        if self.screen is None:
            self.screen = pygame.display.set_mode((width, height + 30))
        surface = pygame.surfarray.make_surface(frame.transpose(1, 0, 2))
        self.screen.fill((255, 255, 255))
        self.screen.blit(surface, (0, 0))
        self.screen.blit(self.font.render(caption[:100], True, (0, 0, 0)), (5, height + 7))
        pygame.event.pump()
        self.clock.tick(self.fps)
        pygame.display.flip()

    def close(self) -> None:
        self.pygame.display.quit()
        self.pygame.quit()
