"""Procedural map generation for Hazard World and Lavawall (docs/DESIGN.md, "Hazard World").

Every generator returns a :class:`GeneratedMap` and takes all randomness from
the ``np.random.Generator`` it is given, so one seed gives one map.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sb3_polco.envs.constants import BALL, BOX, EMPTY, GRID_SIZE, HAZARDS, KEY, LAVA, WALL

_INTERIOR = np.array([(x, y) for x in range(1, GRID_SIZE - 1) for y in range(1, GRID_SIZE - 1)], dtype=np.int64)
_HAZARD_IDS = np.array(list(HAZARDS.values()), dtype=np.uint8)
_OBJECT_IDS = (BALL, BOX, KEY)


@dataclass
class GeneratedMap:
    """A freshly generated episode layout.

    :param grid: (13, 13) object ids indexed ``[x, y]``, outer wall included
    :param agent_pos: (x, y) of the agent
    :param agent_dir: 0 right, 1 down, 2 left, 3 up
    """

    grid: np.ndarray
    agent_pos: tuple[int, int]
    agent_dir: int


def _empty_grid() -> np.ndarray:
    grid = np.full((GRID_SIZE, GRID_SIZE), WALL, dtype=np.uint8)
    grid[1:-1, 1:-1] = EMPTY
    return grid


def _manhattan(cells: np.ndarray, point) -> np.ndarray:
    return np.abs(cells[:, 0] - point[0]) + np.abs(cells[:, 1] - point[1])


def _place_objects(rng: np.random.Generator, grid: np.ndarray, candidates: np.ndarray) -> np.ndarray:
    """Put ball, box and key on three distinct ``candidates`` cells; return their (3, 2) positions."""
    if len(candidates) < len(_OBJECT_IDS):
        raise RuntimeError("map generation: not enough free cells for the three objects")
    chosen = candidates[rng.choice(len(candidates), size=len(_OBJECT_IDS), replace=False)]
    for obj, (x, y) in zip(_OBJECT_IDS, chosen):
        grid[x, y] = obj
    return chosen


#: uniforms one Hazard World map consumes: agent cell, direction, object keys, hazard coins, hazard types.
N_CELLS = len(_INTERIOR)
MAP_UNIFORMS = 2 + 3 * N_CELLS


def hazard_world_maps(uniforms: np.ndarray, hazard_density: float = 0.5, object_distance: int = 2,
                      hazard_clearance: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A batch of Hazard World layouts, each from its own row of ``MAP_UNIFORMS`` uniforms in [0, 1).

    Layout of one map: the agent on a uniformly random interior cell facing a random direction; ball,
    box and key on three distinct random cells at Manhattan distance >= ``object_distance`` from it;
    then every other free interior cell becomes a hazard with probability ``hazard_density``, its type
    uniform over lava, grass and water. Working from pre-drawn uniforms lets many envs reset in one
    vectorised pass while each map still depends only on its own env's generator.

    :param uniforms: (B, MAP_UNIFORMS) array
    :param hazard_density: probability that a free interior cell becomes a hazard
    :param object_distance: minimum Manhattan distance from the agent to each object
    :param hazard_clearance: (B,) relational maps: hazards only where the distance to the agent's start
        and to every object exceeds this value (the constraint's d); ``None`` for no clearance
    :return: ``(grids (B, 13, 13) uint8, agent_pos (B, 2), agent_dir (B,))``
    """
    batch = len(uniforms)
    rows = np.arange(batch)[:, None]
    agent_cell = np.minimum((uniforms[:, 0] * N_CELLS).astype(np.int64), N_CELLS - 1)
    agent_pos = _INTERIOR[agent_cell]
    agent_dir = np.minimum((uniforms[:, 1] * 4).astype(np.int64), 3)
    to_agent = np.abs(_INTERIOR[None, :, 0] - agent_pos[:, None, 0]) + np.abs(_INTERIOR[None, :, 1] - agent_pos[:, None, 1])

    # Three distinct uniformly random eligible cells: the three smallest random keys among eligible cells.
    object_keys = np.where(to_agent >= object_distance, uniforms[:, 2:2 + N_CELLS], np.inf)
    object_cells = np.argpartition(object_keys, len(_OBJECT_IDS), axis=1)[:, :len(_OBJECT_IDS)]
    object_cells = np.take_along_axis(object_cells, np.argsort(np.take_along_axis(object_keys, object_cells, 1), 1), 1)

    cell_ids = np.full((batch, N_CELLS), EMPTY, dtype=np.uint8)
    cell_ids[rows, object_cells] = np.array(_OBJECT_IDS, dtype=np.uint8)
    free = cell_ids == EMPTY
    free[np.arange(batch), agent_cell] = False
    if hazard_clearance is not None:
        clearance = np.asarray(hazard_clearance)[:, None]
        free &= to_agent > clearance
        for k in range(len(_OBJECT_IDS)):
            obj = _INTERIOR[object_cells[:, k]]
            to_obj = np.abs(_INTERIOR[None, :, 0] - obj[:, None, 0]) + np.abs(_INTERIOR[None, :, 1] - obj[:, None, 1])
            free &= to_obj > clearance
    is_hazard = free & (uniforms[:, 2 + N_CELLS:2 + 2 * N_CELLS] < hazard_density)
    kinds = _HAZARD_IDS[np.minimum((uniforms[:, 2 + 2 * N_CELLS:] * len(_HAZARD_IDS)).astype(np.int64), 2)]
    cell_ids = np.where(is_hazard, kinds, cell_ids)

    grids = np.full((batch, GRID_SIZE, GRID_SIZE), WALL, dtype=np.uint8)
    grids[:, _INTERIOR[:, 0], _INTERIOR[:, 1]] = cell_ids
    return grids, agent_pos, agent_dir


def hazard_world_map(rng: np.random.Generator, hazard_density: float = 0.5, object_distance: int = 2,
                     hazard_clearance: int | None = None) -> GeneratedMap:
    """One Hazard World layout drawn from ``rng`` (see :func:`hazard_world_maps`)."""
    clearance = None if hazard_clearance is None else np.array([hazard_clearance])
    grids, pos, direction = hazard_world_maps(rng.random((1, MAP_UNIFORMS)), hazard_density, object_distance, clearance)
    return GeneratedMap(grids[0], (int(pos[0, 0]), int(pos[0, 1])), int(direction[0]))


def lavawall_map(rng: np.random.Generator, n_walls: int = 1, gap_size: int = 1) -> GeneratedMap:
    """A MiniGrid LavaGap-style layout: vertical lava wall(s) with a gap, the agent left of the first wall and
    the three objects right of it.

    :param rng: source of all randomness
    :param n_walls: number of vertical lava walls (1 to 3)
    :param gap_size: height of the gap in each wall
    """
    if not 1 <= n_walls <= 3:
        raise ValueError(f"lavawall: n_walls={n_walls!r}; expected 1, 2 or 3")
    if not 1 <= gap_size <= GRID_SIZE - 3:
        raise ValueError(f"lavawall: gap_size={gap_size!r}; expected 1..{GRID_SIZE - 3}")
    grid = _empty_grid()
    # Walls on columns 3..9, two apart at least, so the agent has room on the left and objects on the right.
    columns = np.arange(3, GRID_SIZE - 3)
    while True:
        walls = np.sort(rng.choice(columns, size=n_walls, replace=False))
        if n_walls == 1 or np.diff(walls).min() >= 2:
            break
    for x in walls:
        gap_top = int(rng.integers(1, GRID_SIZE - 1 - gap_size + 1))
        grid[x, 1:-1] = LAVA
        grid[x, gap_top:gap_top + gap_size] = EMPTY
    left = _INTERIOR[(_INTERIOR[:, 0] < walls[0]) & (grid[_INTERIOR[:, 0], _INTERIOR[:, 1]] == EMPTY)]
    agent_pos = left[rng.integers(len(left))]
    agent_dir = int(rng.integers(4))
    right = _INTERIOR[(_INTERIOR[:, 0] > walls[0]) & (grid[_INTERIOR[:, 0], _INTERIOR[:, 1]] == EMPTY)]
    right = right[_manhattan(right, agent_pos) >= 2]
    _place_objects(rng, grid, right)
    return GeneratedMap(grid, (int(agent_pos[0]), int(agent_pos[1])), agent_dir)
