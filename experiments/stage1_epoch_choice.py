"""Does Stage 1's choice of epoch on its held-out validation texts beat keeping the last epoch, on unseen texts?

Stage 1 holds out ``val_fraction`` of each key's texts and keeps each module from the epoch of its lowest
validation loss; with ``val_fraction=0`` it fits on every text and keeps the last epoch. On the **train** split only
(the test split is never read): for each fold, ``--score-fraction`` of every key's texts is set aside as the scoring
set, and both recipes are pre-trained on the rest (same seed), then scored on one shared set of random-policy
trajectories played with the set-aside texts (read with the repair of unknown words, as an agent reads them).

    python experiments/stage1_epoch_choice.py --kind budgetary --data-dir ../shared/hazardworld --folds 5 \\
        --out runs/stage1_epoch_choice.json

Prints, per fold and recipe, cell accuracy, AUC, mask BCE, ĥ_C MSE, the mean ĥ_C − h_C per h_C (budgetary), and the
epochs kept.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch

from sb3_polco.interpreter.dataset import collect_rollouts
from sb3_polco.interpreter.evaluation import predict_rollouts
from sb3_polco.interpreter.stage1 import PretrainSettings, prediction_metrics, pretrain
from sb3_polco.interpreter.text_source import split_texts
from sb3_polco.text import make_text_source
from sb3_polco.utils import atomic_write_bytes

#: recipe name -> the Stage-1 validation fraction it pre-trains with (0: no validation part, the last epoch kept)
RECIPES = {"chosen epoch (val_fraction 0.1, the default)": 0.1, "last epoch (val_fraction 0)": 0.0}


def score(probs: np.ndarray, cost_pred: np.ndarray, data) -> dict:
    """The Stage-1 metrics of one model on ``data``, and ĥ_C's mean signed error per budget."""
    metrics = prediction_metrics(probs, cost_pred, data)
    out = {k: round(float(metrics[k]), 4) for k in ("acc", "auc", "bce", "mse")}
    limits = np.asarray(data.cost_limits, dtype=np.float64)
    out["bias_by_h_C"] = {int(h): round(float(np.mean(cost_pred[limits == h] - h)), 3) for h in np.unique(limits)}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kind", default="budgetary")
    parser.add_argument("--data-dir", required=True)
    parser.add_argument("--folds", type=int, nargs="+", default=[0, 1, 2, 3, 4],
                        help="fold indices (split seed 1000 + fold), e.g. 0 1 2 in one process and 3 4 in another")
    parser.add_argument("--score-fraction", type=float, default=0.2, help="fraction of each key's texts set aside")
    parser.add_argument("--score-trajectories", type=int, default=500)
    parser.add_argument("--seed", type=int, default=0, help="Stage-1 seed of both recipes")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", required=True)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    source = make_text_source(args.kind, "train", data_dir=args.data_dir, source="crowd")
    folds = []
    for fold in args.folds:
        fit_source, score_source = split_texts(source, args.score_fraction, 1000 + fold)
        data = collect_rollouts(args.kind, score_source, args.score_trajectories, seed=2000 + fold)
        row = {"fold": fold, "n_scored_texts": len(score_source), "recipes": {}}
        for name, val_fraction in RECIPES.items():
            settings = PretrainSettings(args.kind, val_fraction=val_fraction, seed=args.seed, threads=args.threads)
            model, report = pretrain(settings, source=fit_source, progress=False, log=None)
            result = score(*predict_rollouts(model, data), data)
            result["epochs_kept"] = report["best_epoch"] or "last"
            row["recipes"][name] = result
            print(f"fold {fold}, {name}: {result}", flush=True)
        folds.append(row)

    summary = {
        name: {metric: round(float(np.mean([f["recipes"][name][metric] for f in folds])), 4)
               for metric in ("acc", "auc", "bce", "mse")}
        for name in RECIPES
    }
    print(json.dumps(summary, indent=1))
    atomic_write_bytes(args.out, json.dumps({"args": vars(args), "folds": folds, "summary": summary}, indent=1).encode())


if __name__ == "__main__":
    main()
