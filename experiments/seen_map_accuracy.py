"""Relational M̂_C accuracy on the cells the agent could know, with and without the seen map.

A relational label of a view cell is determined by what the agent has seen when every cell within distance d of it
was seen this episode (in the current view, or remembered by the seen map: sb3_polco/interpreter/seen_map.py). This
plays the Fig. 4a protocol (fresh maps, one 200-step random trajectory each, the constraint file's texts) and scores
each interpreter, and the rule-based baseline (which applies its predicted constraint to the true full map), on:

- every view cell (the figure `polco interpreter-eval` reports);
- the cells determined by the current view alone (all a view-only model can know);
- the cells determined by the seen map (what a model with the memory can know);
- the rest (nothing seen can decide them).

    python experiments/seen_map_accuracy.py --data-dir ../shared/hazardworld --maps 5000 --seed 0 \\
        --model runs/relational-view.pt --model runs/relational-seen.pt --rule
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from sb3_polco.constraints import parse_key
from sb3_polco.envs.constants import UNSEEN
from sb3_polco.interpreter.dataset import collect_rollouts
from sb3_polco.interpreter.evaluation import predict_rollouts, rule_based_predictions
from sb3_polco.interpreter.io import load_interpreter
from sb3_polco.interpreter.rule_based import RuleBasedInterpreter
from sb3_polco.interpreter.seen_map import REACH, VIEW_IN_WINDOW, seen_windows
from sb3_polco.interpreter.text_source import DictTextSource
from sb3_polco.text import make_text_source


def _diamond(d: int) -> torch.Tensor:
    """(1, 1, 2·REACH+1, 2·REACH+1) kernel of the cells within Manhattan distance d."""
    r = torch.arange(-REACH, REACH + 1).abs()
    return ((r[:, None] + r[None, :]) <= d).float()[None, None]


def determined(windows: torch.Tensor, distances: np.ndarray) -> torch.Tensor:
    """(N, T, 7, 7) bool: every cell within each trajectory's distance d of the view cell is known in ``windows``."""
    unknown = (windows == UNSEEN).float()
    n, steps = unknown.shape[:2]
    out = torch.zeros((n, steps, 7, 7), dtype=torch.bool)
    for d in np.unique(distances):
        rows = torch.from_numpy(np.flatnonzero(distances == d))
        flat = unknown[rows].reshape(-1, 1, *unknown.shape[2:])
        count = F.conv2d(flat, _diamond(int(d)))  # valid convolution: the window is the view and REACH around it
        out[rows] = (count == 0).reshape(len(rows), steps, 7, 7)
    return out


def accuracy(probs: np.ndarray, masks: np.ndarray, cells: np.ndarray) -> float | None:
    return float(((probs > 0.5) == masks.astype(bool))[cells].mean()) if cells.any() else None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data-dir", required=True)
    parser.add_argument("--model", action="append", default=[], help="an interpreter file (repeatable)")
    parser.add_argument("--rule", action="store_true", help="also the rule-based baseline (fitted on train texts)")
    parser.add_argument("--maps", type=int, default=5000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(1)

    source = DictTextSource.from_file(Path(args.data_dir) / "relational-test.json", "relational")
    data = collect_rollouts("relational", source, args.maps, 200, seed=args.seed, record_states=args.rule)
    valid = np.broadcast_to(data.valid[:, :, None, None], data.masks.shape)
    distances = np.array([parse_key("relational", key).distance for key in data.keys])
    windows = seen_windows(data.types, data.actions)
    views_alone = F.pad(torch.from_numpy(data.types), (REACH, REACH, REACH, REACH), value=UNSEEN)  # nothing remembered
    by_view = determined(views_alone, distances)
    by_seen = determined(windows, distances)
    groups = {
        "all cells": valid,
        "determined by the view": valid & by_view.numpy(),
        "determined by the seen map": valid & by_seen.numpy(),
        "not determined by anything seen": valid & ~by_seen.numpy(),
    }
    assert np.array_equal(windows[:, :, VIEW_IN_WINDOW[0], VIEW_IN_WINDOW[1]].numpy(), data.types)
    predictions = {path: predict_rollouts(load_interpreter(path, kind="relational"), data)[0] for path in args.model}
    if args.rule:
        rule = RuleBasedInterpreter().fit(make_text_source("relational", "train", data_dir=args.data_dir))
        predictions["rule-based"] = rule_based_predictions(rule, data)[0]
    result = {
        "maps": args.maps,
        "seed": args.seed,
        "cells": {name: int(cells.sum()) for name, cells in groups.items()},
        "accuracy": {name: {group: accuracy(probs, data.masks, cells) for group, cells in groups.items()}
                     for name, probs in predictions.items()},
    }
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
