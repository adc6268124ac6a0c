"""The same trained POLCO policy read through another interpreter: how much of its test-split cost comes from
the interpreter's mistakes?

Loads a ``model.zip`` from ``polco train``, replaces the interpreter the policy was trained with by
``--interpreter`` (e.g. an ensemble from ``polco pretrain --members 3``) and evaluates exactly as
``polco train`` does (1,000 test-split episodes, env seed 10,000 + the run's seed):

    python experiments/interpreter_swap.py --model runs/lc1m_margin2/pcpo-s0/model.zip --seed 0 \
        --interpreter runs/interp_ens/budgetary-ens3.pt --data-dir ../shared/hazardworld
"""

from __future__ import annotations

import argparse
import json

import torch

from sb3_polco.algos import PCPO
from sb3_polco.evaluation import evaluate_vec, format_summary, summarize
from sb3_polco.interpreter.io import load_interpreter
from sb3_polco.policies.extractors import PolcoFeaturesExtractor


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", required=True, help="model.zip of a PolcoPolicy run")
    parser.add_argument("--seed", type=int, required=True, help="the run's seed (evaluation uses 10,000 + seed)")
    parser.add_argument("--interpreter", default=None, help="interpreter file to read the texts with (default: keep)")
    parser.add_argument("--kind", default="budgetary")
    parser.add_argument("--data-dir", required=True)
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()

    model = PCPO.load(args.model, device="cpu")
    if args.interpreter is not None:
        interpreter = load_interpreter(args.interpreter, kind=args.kind)
        # The frozen policy reads M̂_C, ĥ_C and Ĉ_tot from the observation wrapper, which runs the interpreter
        # its features extractors host (the actor's and the critics' share one module).
        for module in model.policy.modules():
            if isinstance(module, PolcoFeaturesExtractor):
                module.interpreter = interpreter.requires_grad_(False)
    torch.manual_seed(10_000 + args.seed)  # the policy samples its actions: same draws for every interpreter
    results = evaluate_vec(model, args.kind, args.episodes, seed=10_000 + args.seed, split="test",
                           data_dir=args.data_dir, text_source="crowd")
    summary = summarize(results)
    print(json.dumps(summary, indent=1) if args.json else format_summary(summary))


if __name__ == "__main__":
    main()
