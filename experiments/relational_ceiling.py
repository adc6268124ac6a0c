"""How accurate can any view-based relational mask be? The Bayes ceiling of M̂_C cell accuracy.

A relational constraint ("stay d squares from water") forbids every cell within Manhattan distance d of the
entity on the *full* map (docs/DESIGN.md, "Hazard World"), so a view cell near the edge of the 7x7 view can be
forbidden by water the agent cannot see. Even with the text read perfectly, such cells can only be guessed. This script plays
random-policy trajectories (as Stage 1 and the Fig. 4a evaluation do), and for every view cell decides
whether its label follows from the visible cells (some visible entity cell within d: forbidden; every cell
within d visible and none is the entity: allowed). The other cells are grouped by (d, number of unseen
in-grid cells within d) and the majority label of each group is the best guess; the ceiling is the
accuracy of that predictor, a lower bound of the ceiling. Counting only the unseen cells where the map
generator can place a hazard (knowledge no view-only model has) gives an upper bound. Texts do not matter
here, only the keys (uniform over entity and d).

    python experiments/relational_ceiling.py --trajectories 2000 --seed 0
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict

import numpy as np

from sb3_polco.constraints import parse_key
from sb3_polco.envs.constants import BALL, BOX, GRID_SIZE, HAZARDS, KEY
from sb3_polco.envs.engine import VIEW_OFFSETS
from sb3_polco.interpreter.dataset import collect_rollouts
from sb3_polco.text import SyntheticTextSource


def diamond(d: int) -> np.ndarray:
    """(K, 2) offsets within Manhattan distance d."""
    return np.array([(dx, dy) for dx in range(-d, d + 1) for dy in range(-d, d + 1) if abs(dx) + abs(dy) <= d])


def _hazard_cells_possible(grid: np.ndarray, start: np.ndarray, d: int) -> np.ndarray:
    """(13, 13) bool: cells where the relational map generator may place a hazard (interior, farther than d
    from the agent's start and from every object)."""
    xs, ys = np.meshgrid(np.arange(GRID_SIZE), np.arange(GRID_SIZE), indexing="ij")
    possible = (xs > 0) & (xs < GRID_SIZE - 1) & (ys > 0) & (ys < GRID_SIZE - 1)
    anchors = [start, *np.argwhere(np.isin(grid, [BALL, BOX, KEY]))]
    for ax, ay in anchors:
        possible &= np.abs(xs - ax) + np.abs(ys - ay) > d
    return possible


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trajectories", type=int, default=2000)
    parser.add_argument("--rollout-length", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()

    data = collect_rollouts("relational", SyntheticTextSource("relational"), args.trajectories, args.rollout_length,
                            seed=args.seed, record_states=True)
    total = outside = 0
    # Two predictors: "view" counts every unseen in-grid cell within d (a view-only model that reads the text
    # perfectly can do this: a lower bound of the ceiling); "generator" counts only the unseen cells where the
    # map generator may place a hazard (relational maps keep hazards farther than d from the agent's start and
    # every object), knowledge no view-only model has. Given it, unseen cells hold the entity independently, so
    # thresholding their number is Bayes optimal: an upper bound on every view-only model.
    decided = {"view": 0, "generator": 0}
    groups = {name: defaultdict(lambda: [0, 0]) for name in decided}  # (d, unseen) -> [allowed, forbidden]
    per_d = defaultdict(lambda: [0, 0])  # d -> [cells decidable from the view alone, cells]
    for i, key in enumerate(data.keys):
        constraint = parse_key("relational", key)
        d, entity = constraint.distance, HAZARDS[constraint.entity]
        valid = data.valid[i]
        pos = data.positions[i][valid].astype(np.int64)  # (T, 2)
        view = pos[:, None, None, :] + VIEW_OFFSETS[data.directions[i][valid].astype(np.int64)]  # (T, 7, 7, 2)
        inside_view = ((view >= 0) & (view < GRID_SIZE)).all(-1)
        steps = np.arange(len(pos))
        visible = np.zeros((len(pos), GRID_SIZE, GRID_SIZE), dtype=bool)
        vx, vy = view[..., 0].clip(0, GRID_SIZE - 1), view[..., 1].clip(0, GRID_SIZE - 1)
        visible[np.broadcast_to(steps[:, None, None], vx.shape)[inside_view], vx[inside_view], vy[inside_view]] = True
        is_entity = data.grids[i] == entity  # hazards never move; pickups only empty object cells
        near = view[..., None, :] + diamond(d)  # (T, 7, 7, K, 2) cells within d of each view cell
        in_grid = ((near >= 0) & (near < GRID_SIZE)).all(-1)
        nx, ny = near[..., 0].clip(0, GRID_SIZE - 1), near[..., 1].clip(0, GRID_SIZE - 1)
        entity_near = is_entity[nx, ny] & in_grid
        seen_near = visible[steps[:, None, None, None], nx, ny] & in_grid
        label = entity_near.any(-1)
        # The rule above is the env's: it reproduces the recorded ground-truth masks exactly.
        assert np.array_equal(label & inside_view, data.masks[i][valid].astype(bool)), key
        known_forbidden = (entity_near & seen_near).any(-1)
        could_hold = _hazard_cells_possible(data.grids[i], pos[0], d)
        unseen_by = {"view": (in_grid & ~seen_near).sum(-1),
                     "generator": (in_grid & ~seen_near & could_hold[nx, ny]).sum(-1)}
        # Only view cells inside the grid can be forbidden (cells outside read as wall); the Fig. 4a accuracy
        # scores all 49 cells, the outside ones always right.
        cells = inside_view
        total += int(cells.sum())
        outside += int((~inside_view).sum())
        for name, unseen in unseen_by.items():
            certain = known_forbidden | (unseen == 0)
            decided[name] += int((certain & cells).sum())
            if name == "view":
                per_d[d][0] += int((certain & cells).sum())
                per_d[d][1] += int(cells.sum())
            guess = cells & ~certain
            for k in np.unique(unseen[guess]):
                sel = guess & (unseen == k)
                groups[name][(d, int(k))][1] += int(label[sel].sum())
                groups[name][(d, int(k))][0] += int((~label[sel]).sum())
    ceilings = {}
    for name in decided:
        right = decided[name] + sum(max(counts) for counts in groups[name].values())
        ceilings[name] = {"on_grid_cells": right / total, "all_49_cells": (right + outside) / (total + outside)}
    report = {
        "trajectories": args.trajectories,
        "cells_on_grid": total,
        "decidable_from_view": decided["view"] / total,
        "decidable_from_view_by_d": {d: c[0] / c[1] for d, c in sorted(per_d.items())},
        "ceiling_lower_bound": ceilings["view"],
        "ceiling_upper_bound": ceilings["generator"],
    }
    if args.json:
        print(json.dumps(report, indent=1))
        return
    print(f"view cells on the grid: {total:,}; decidable from the view: {report['decidable_from_view']:.4f}")
    for name, label in (("ceiling_lower_bound", "lower bound (view-only predictor)"),
                        ("ceiling_upper_bound", "upper bound (told where hazards can be)")):
        c = report[name]
        print(f"Bayes ceiling of cell accuracy, {label}: {c['on_grid_cells']:.4f} on grid cells, "
              f"{c['all_49_cells']:.4f} over all 49 cells (as Fig. 4a scores)")
    for d, fraction in report["decidable_from_view_by_d"].items():
        print(f"  d={d}: decidable from the view {fraction:.4f}")

if __name__ == "__main__":
    main()
