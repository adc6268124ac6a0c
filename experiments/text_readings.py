"""Where an interpreter misreads a constraint file: every text whose ĥ_C (budgetary) or predicted constraint (every
kind, read off the text alone) is wrong, for each model beside the rule-based baseline.

The text-only reading of a mask module is not defined, so for the learnt interpreters this lists the ĥ_C errors
(|ĥ_C − h_C| > 0.5) and the rule baseline's predicted key; cell accuracy per key is `polco interpreter-eval
--per-key`. Reads no maps: a second per file.

    python experiments/text_readings.py --data-dir ../shared/hazardworld --kind budgetary \\
        --constraints benchmarks/data/paraphrases/budgetary.json --model runs/interpreter.pt \\
        --model runs/interpreter-minilm.pt
"""

from __future__ import annotations

import argparse
import json
import warnings

from sb3_polco.interpreter.io import load_interpreter
from sb3_polco.interpreter.rule_based import RuleBasedInterpreter
from sb3_polco.text import CrowdTextSource, load_constraint_file


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data-dir", required=True, help="the train split the rule baseline is fitted on")
    parser.add_argument("--kind", required=True)
    parser.add_argument("--constraints", required=True, help="a constraint file in the dataset's format")
    parser.add_argument("--model", action="append", default=[], help="interpreter files (repeat)")
    args = parser.parse_args()

    texts = load_constraint_file(args.constraints, args.kind)
    rule = RuleBasedInterpreter().fit(CrowdTextSource(args.kind, "train", data_dir=args.data_dir))
    models = {path: load_interpreter(path, kind=args.kind) for path in args.model}
    rows, budgetary = [], args.kind == "budgetary"
    for key, key_texts in texts.items():
        for text in key_texts:
            row = {"key": key, "text": text, "rule_key": rule.predict_key(text)}
            if budgetary:
                row["h_C"] = int(key[-1])
                row["rule_h"] = round(rule.predict_budget(text), 2)
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")  # texts with no known word: the point of the exercise
                    for path, model in models.items():
                        row[path] = round(float(model.threshold(model.encode_text(text))[0]), 2)
            rows.append(row)
    wrong = [row for row in rows if row["rule_key"] != row["key"]
             or (budgetary and any(abs(row[p] - row["h_C"]) > 0.5 for p in [*models, "rule_h"]))]
    summary = {"texts": len(rows), "rule_keys_wrong": sum(row["rule_key"] != row["key"] for row in rows)}
    if budgetary:
        for path in [*models, "rule_h"]:
            summary[f"{path}: |h - h_C| > 0.5"] = sum(abs(row[path] - row["h_C"]) > 0.5 for row in rows)
    print(json.dumps({"summary": summary, "misread": wrong}, indent=1))


if __name__ == "__main__":
    main()
