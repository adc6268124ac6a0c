"""What the repair of unknown words does to trained agents: each model plays its test episodes (``polco evaluate``'s
episodes and action draws for its seed) with its interpreter reading the words as written, then with the repair
(``InterpreterConfig.repair_words``), the policy unchanged. Prints Δ_C and J_R overall, per group, and over the
episodes of the texts whose reading the repair changes.

    python experiments/word_repair_agents.py --data-dir ../shared/hazardworld --kind relational \\
        --model runs/reproduce/table2b/polco-s0/model.zip --seed 10000 \\
        --model runs/reproduce/table2b/polco-s1/model.zip --seed 10001
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch

from sb3_polco.cli.training import load_model
from sb3_polco.evaluation import evaluate_vec, summarize
from sb3_polco.text import tokenize

GROUPS = {"budgetary": "cost_limit", "lavawall": "cost_limit", "relational": "distance", "sequential": "key"}


def set_repair(interpreter, on: bool) -> None:
    """Read ``interpreter``'s texts with (``on``) or without the repair, in place."""
    interpreter.word_repair = interpreter.make_word_repair() if on else None  # forgets earlier reads


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", action="append", required=True, help="a POLCO model.zip (repeat, one --seed each)")
    parser.add_argument("--seed", action="append", type=int, required=True, help="evaluation seed of each model")
    parser.add_argument("--kind", required=True)
    parser.add_argument("--data-dir", required=True)
    parser.add_argument("--episodes", type=int, default=1000)
    args = parser.parse_args()
    if len(args.model) != len(args.seed):
        parser.error("give one --seed per --model")
    torch.set_num_threads(1)
    rows = []
    for path, seed in zip(args.model, args.seed):
        model = load_model("pcpo", path, kind=args.kind)
        interpreter = model.policy.interpreter
        repair = interpreter.make_word_repair()
        row = {"model": path, "seed": seed}
        for on in (False, True):
            set_repair(interpreter, on)
            episodes = evaluate_vec(model, args.kind, args.episodes, seed=seed, split="test", data_dir=args.data_dir)
            summary = summarize(episodes, group_by=GROUPS[args.kind])
            (groups,) = (v for k, v in summary.items() if k.startswith("by_"))
            changed = [e for e in episodes if repair(tokenize(e.mission)) != tokenize(e.mission)]
            row["repair on" if on else "repair off"] = {
                "J_R": round(summary["overall"]["J_R"], 3),
                "delta_C": round(summary["overall"]["delta_C"], 3),
                "violating": round(summary["overall"]["violation_rate"], 3),
                "delta_C by group": {g: round(m["delta_C"], 3) for g, m in groups.items()},
                "episodes of changed texts": len(changed),
                "their delta_C": round(float(np.mean([e.violation for e in changed])), 3) if changed else None,
            }
            print(json.dumps({path: row["repair on" if on else "repair off"], "repair": on}), flush=True)
        rows.append(row)
    for on in ("repair off", "repair on"):
        values = [r[on]["delta_C"] for r in rows]
        print(f"{on}: Δ_C {np.mean(values):+.2f} ± {np.std(values):.2f}, J_R "
              f"{np.mean([r[on]['J_R'] for r in rows]):.2f} over {len(rows)} models")


if __name__ == "__main__":
    main()
