"""How an ensemble interpreter's two readings mark the forbidden cells: the mean of its members or the most cautious.

Plays random-policy trajectories on fresh maps with the texts an ensemble file held out in Stage 1 (its validation
split, rebuilt from the settings the file records; ``--split test`` for the dataset's test split) and scores M̂_C > 0.5
on every cell of every observation, per constraint key: the recall of the forbidden cells (what warns the agent, and
what Ĉ_tot and the estimated cost PCPO trains on count) and the false-positive rate over the free cells (what the
agent avoids for nothing), under ``ensemble_reading`` "mean" and "pessimistic"::

    python experiments/ensemble_reading.py --model runs/sequential-ens3-rep.pt --data-dir ../shared/hazardworld
"""

from __future__ import annotations

import argparse

import numpy as np


def cell_rates(predicted: np.ndarray, truth: np.ndarray, valid: np.ndarray) -> tuple[float, float]:
    """(recall of the forbidden cells, false-positive rate of the free cells) over the valid observations."""
    valid = np.broadcast_to(valid[..., None, None], truth.shape)
    forbidden, free = truth & valid, ~truth & valid
    return (predicted & forbidden).sum() / max(forbidden.sum(), 1), (predicted & free).sum() / max(free.sum(), 1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("::")[0], formatter_class=argparse.RawTextHelpFormatter)
    parser.add_argument("--model", required=True, help="an ensemble interpreter file (polco pretrain --members K)")
    parser.add_argument("--data-dir", required=True)
    parser.add_argument("--split", choices=["validation", "test"], default="validation")
    parser.add_argument("--maps", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=123)
    args = parser.parse_args()

    import torch

    from sb3_polco.interpreter.dataset import collect_rollouts
    from sb3_polco.interpreter.evaluation import predict_rollouts
    from sb3_polco.interpreter.io import load_interpreter, read_payload
    from sb3_polco.interpreter.stage1 import PretrainSettings, text_split
    from sb3_polco.text import make_text_source

    torch.set_num_threads(1)
    model = load_interpreter(args.model)
    kind = model.kind.value
    if args.split == "validation":
        settings = PretrainSettings.from_dict(read_payload(args.model)["info"]["settings"])
        _, source, _, _ = text_split(settings, make_text_source(kind, "train", data_dir=args.data_dir))
    else:
        source = make_text_source(kind, "test", data_dir=args.data_dir)
    data = collect_rollouts(kind, source, args.maps, seed=args.seed)
    predicted = {}
    for reading in ("mean", "pessimistic"):
        model.ensemble_reading = reading
        predicted[reading] = predict_rollouts(model, data)[0] > 0.5
    truth, keys = data.masks.astype(bool), np.array(data.keys)
    print(f"{args.model}, {args.split} texts ({len(set(data.texts))}), {args.maps} maps x {data.rollout_length} "
          f"steps, seed {args.seed}: M̂_C > 0.5 on the forbidden cells (recall) and on the free cells (FPR)\n")
    print("| key | maps | mean: recall / FPR | pessimistic: recall / FPR |\n|---|---|---|---|")
    for key in [*sorted(set(keys)), "all"]:
        rows = np.ones(len(keys), dtype=bool) if key == "all" else keys == key
        cells = [cell_rates(predicted[r][rows], truth[rows], data.valid[rows]) for r in ("mean", "pessimistic")]
        print(f"| {key} | {rows.sum()} | " + " | ".join(f"{rec:.3f} / {fpr:.4f}" for rec, fpr in cells) + " |")


if __name__ == "__main__":
    main()
