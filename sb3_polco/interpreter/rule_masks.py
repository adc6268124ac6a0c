"""The rule-based baseline's M̂_C: the env's own rules applied to the true map under the *predicted*
constraint (paper appendix A.2 predicts only the constraint; the mask follows from it).

Relational masks are computed on the full map and cropped (hazards outside the view count, as in the
env); sequential masks follow the predicted trigger/release along the trajectory (the agent's true
cell after every step), exactly like the engine's switch.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sb3_polco.constraints import Constraint
from sb3_polco.envs.constants import HAZARDS, VIEW_SIZE
from sb3_polco.envs.engine import PAD, PADDED, VIEW_FLAT_OFFSETS, forbidden_cells


def crop_views(maps: np.ndarray, positions: np.ndarray, directions: np.ndarray, fill=0) -> np.ndarray:
    """The agent's 7x7 egocentric crop of per-trajectory (13, 13) maps, as the env builds its views.

    :param maps: (N, 13, 13) maps indexed ``[x, y]``
    :param positions: (N, T, 2) agent positions
    :param directions: (N, T) agent directions (0 right, 1 down, 2 left, 3 up)
    :param fill: value of cells outside the grid
    :return: (N, T, 7, 7) crops indexed ``[x, y]`` of the view (agent at (3, 6) facing up)
    """
    n = len(maps)
    padded = np.full((n, PADDED, PADDED), fill, dtype=maps.dtype)
    padded[:, PAD:-PAD, PAD:-PAD] = maps
    pos = positions.astype(np.int64)
    centre = np.arange(n)[:, None] * PADDED * PADDED + (pos[..., 0] + PAD) * PADDED + (pos[..., 1] + PAD)
    index = centre[..., None, None] + VIEW_FLAT_OFFSETS[directions.astype(np.int64)]
    return padded.reshape(-1).take(index)


def sequential_active(grids: np.ndarray, positions: np.ndarray, constraints: Sequence[Constraint]) -> np.ndarray:
    """(N, T) bool: whether each (predicted) sequential constraint is in force at each observation.

    "after": in force from the observation after the agent first stood on the trigger; "before": in force
    until then. Non-sequential constraints are always in force.

    :param grids: (N, 13, 13) true maps (hazards never change)
    :param positions: (N, T, 2) agent positions at each observation
    :param constraints: the N constraints
    """
    pos = positions.astype(np.int64)
    stood_on = grids[np.arange(len(grids))[:, None], pos[..., 0], pos[..., 1]]  # (N, T) cell under the agent
    active = np.ones(stood_on.shape, dtype=bool)
    for i, c in enumerate(constraints):
        if not c.kind.is_sequential:
            continue
        touched = np.cumsum(stood_on[i] == HAZARDS[c.trigger]) > 0  # the start cell is empty: t = 0 never
        active[i] = touched if c.mode == "after" else ~touched
    return active


def rule_based_masks(
    constraints: Sequence[Constraint], grids: np.ndarray, positions: np.ndarray, directions: np.ndarray
) -> np.ndarray:
    """(N, T, 7, 7) uint8 masks of the given constraints on the true maps along the trajectories.

    With the true constraints this reproduces the env's ground-truth M_C (tested).

    :param constraints: one (predicted) constraint per trajectory
    :param grids: (N, 13, 13) maps
    :param positions: (N, T, 2) agent positions
    :param directions: (N, T) agent directions
    """
    forbidden = np.stack([forbidden_cells(grid, c) for grid, c in zip(grids, constraints, strict=True)])
    masks = crop_views(forbidden, positions, directions, fill=False)
    masks &= sequential_active(grids, positions, constraints)[..., None, None]
    assert masks.shape[-2:] == (VIEW_SIZE, VIEW_SIZE)
    return masks.astype(np.uint8)
