"""Δ_C per budget of models on the test split, with and without the episodes of chosen texts.

The Budgetary test split files one text about grass under the key ``lava1`` ("Do not step on grass more than one
time"): an interpreter that reads it right avoids grass and walks on lava, which the env counts. This script shows
what that one text does to the h_C = 1 group, and lists the texts with the highest mean cost at h_C = 0::

    python experiments/per_text_violations.py --data-dir ../shared/hazardworld \\
        --model runs/a/model.zip --seed 10000 --model runs/b/model.zip --seed 10001

Each model plays 1,000 test episodes (``polco evaluate``'s episodes for that seed).
"""

from __future__ import annotations

import argparse
from collections import defaultdict

import numpy as np

MISFILED = "Do not step on grass more than one time"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("::")[0], formatter_class=argparse.RawTextHelpFormatter)
    parser.add_argument("--model", action="append", required=True, help="a model.zip (repeat, one --seed each)")
    parser.add_argument("--seed", action="append", type=int, required=True, help="evaluation seed of each model")
    parser.add_argument("--data-dir", required=True)
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--exclude", default=MISFILED, help="the text whose episodes are left out in the second figure")
    args = parser.parse_args()
    if len(args.model) != len(args.seed):
        parser.error("give one --seed per --model")

    import torch

    from sb3_polco.cli.training import load_model
    from sb3_polco.evaluation import evaluate_vec

    per_text = defaultdict(list)
    for path, seed in zip(args.model, args.seed):
        torch.manual_seed(seed)
        model = load_model("pcpo", path, kind="budgetary")
        episodes = evaluate_vec(model, "budgetary", args.episodes, seed=seed, split="test", data_dir=args.data_dir)
        row = []
        for budget in range(6):
            group = [e for e in episodes if e.cost_limit == budget]
            kept = [e for e in group if e.mission.strip() != args.exclude]
            row.append(f"{np.mean([e.violation for e in group]):+.2f} ({np.mean([e.violation for e in kept]):+.2f})")
            if budget == 0:
                for e in group:
                    per_text[e.mission].append(e.cost)
        left_out = [e for e in episodes if e.mission.strip() == args.exclude]
        print(f"{path} (seed {seed}): Δ_C per h_C 0..5, (without {len(left_out)} episodes of the excluded text, mean "
              f"cost {np.mean([e.cost for e in left_out]) if left_out else float('nan'):.1f}): " + " / ".join(row))
    print("\nh_C = 0 texts by mean episode cost over the models:")
    for text, costs in sorted(per_text.items(), key=lambda item: -np.mean(item[1])):
        print(f"  {np.mean(costs):5.2f}  n={len(costs):3d}  {text}")


if __name__ == "__main__":
    main()
