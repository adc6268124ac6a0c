"""Does averaging several interpreters (a deep ensemble) interpret unseen sentences better than one?

Repeated random sub-sampling on the **train** split only (the test split is never read): for each fold,
``--val-fraction`` of every key's texts is held out, ``--members`` interpreters are pre-trained with the
default Stage-1 budget on the rest (same held-out split, different seeds), and each member and the ensemble
(mean of the members' M̂_C probabilities and ĥ_C) are scored on one shared set of random-policy trajectories
played with the held-out texts.

    python experiments/interpreter_ensemble_cv.py --kind budgetary --data-dir ../shared/hazardworld \
        --folds 5 --members 3 --out runs/ensemble_cv_budgetary.json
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


def score(probs, cost_pred, data) -> dict:
    metrics = prediction_metrics(probs, cost_pred, data)
    return {k: metrics[k] for k in ("acc", "auc", "mse", "bce")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kind", default="budgetary")
    parser.add_argument("--data-dir", required=True)
    parser.add_argument("--folds", type=int, default=5)
    parser.add_argument("--members", type=int, default=3)
    parser.add_argument("--val-fraction", type=float, default=0.2)
    parser.add_argument("--val-trajectories", type=int, default=500)
    parser.add_argument("--trajectories", type=int, default=5000)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", required=True)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    source = make_text_source(args.kind, "train", data_dir=args.data_dir, source="crowd")
    folds = []
    for fold in range(args.folds):
        split_seed = 1000 + fold
        _, val_source = split_texts(source, args.val_fraction, split_seed)
        val = collect_rollouts(args.kind, val_source, args.val_trajectories, seed=2000 + fold)
        member_probs, member_costs, members = [], [], []
        for member in range(args.members):
            settings = PretrainSettings(
                args.kind, trajectories=args.trajectories, val_fraction=args.val_fraction, seed=member,
                split_seed=split_seed, threads=args.threads,
            )
            model, _ = pretrain(settings, source=source, progress=False, log=None)
            probs, cost_pred = predict_rollouts(model, val)
            member_probs.append(probs)
            member_costs.append(cost_pred)
            members.append(score(probs, cost_pred, val))
            print(f"fold {fold} member {member}: {members[-1]}", flush=True)
        ensemble = score(np.mean(member_probs, axis=0), np.mean(member_costs, axis=0), val)
        print(f"fold {fold} ensemble: {ensemble}", flush=True)
        folds.append({"split_seed": split_seed, "n_val_texts": len(val_source), "members": members,
                      "ensemble": ensemble})

    def mean(rows, key):
        return float(np.mean([row[key] for row in rows]))

    summary = {
        metric: {"member": mean([m for f in folds for m in f["members"]], metric),
                 "ensemble": mean([f["ensemble"] for f in folds], metric)}
        for metric in ("acc", "auc", "mse", "bce")
    }
    print(json.dumps(summary, indent=1))
    atomic_write_bytes(args.out, json.dumps({"args": vars(args), "folds": folds, "summary": summary}, indent=1).encode())


if __name__ == "__main__":
    main()
