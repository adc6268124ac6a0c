"""Does reading unknown words as known ones (``InterpreterConfig.repair_words``) help an interpreter on texts with
typos, and does it cost anything on texts without?

Texts: the held-out validation texts of the interpreter's own Stage 1 (train split; rebuilt from the settings its
file records), as written and with synthetic typos, and the test split as written. Typos, per text, ``--typos``
times: one word of three or more letters drawn uniformly gets one of five errors drawn uniformly: a letter
deleted, a letter inserted, a letter replaced, two neighbouring letters swapped, or the space after it dropped
(run together with the next word). Each set is scored with the repair off and on, on the same maps, by the
interpreter evaluation of ``polco interpreter-eval`` (cell accuracy at 0.5, ROC AUC, ĥ_C MSE) and, for budgetary
texts, by ĥ_C's MSE over the texts (each once).

    python experiments/word_repair.py runs/reproduce/interpreters/budgetary.pt --data-dir ../shared/hazardworld \\
        --maps 1000 --typos 1 --copies 5 --min-edit-lengths 3 4 5 6 --seed 0

``--sets test-texts`` scores each test text that one of the repairs changes on its own maps (``--text-maps``);
``--sets paraphrases`` the held-out paraphrase set of ``benchmarks/data/paraphrases``. For a minilm model each repair
is scored twice: leaving the sentence model's whole-wordpiece words as they are (``repair_spares_wordpieces``, the
default) and repairing every word the vocabulary lacks.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
import string
import time
from pathlib import Path

import numpy as np
import torch

from sb3_polco.interpreter.evaluation import evaluate_interpreter
from sb3_polco.interpreter.io import load_interpreter
from sb3_polco.interpreter.model import ConstraintInterpreter
from sb3_polco.interpreter.stage1 import PretrainSettings, text_split
from sb3_polco.interpreter.text_source import DictTextSource
from sb3_polco.text import WordRepair, make_text_source, tokenize
from sb3_polco.text.repair import MIN_EDIT_LENGTH

_WORD = re.compile(r"[A-Za-z]{3,}")
ERRORS = ("delete", "insert", "replace", "swap", "join")
SETS = ("validation", "typos", "test", "test-texts", "paraphrases")
PARAPHRASES = Path(__file__).resolve().parents[1] / "benchmarks" / "data" / "paraphrases"


def add_typo(text: str, rng: np.random.Generator) -> str:
    """``text`` with one error in one word of three or more letters (the text itself if it has none)."""
    words = list(_WORD.finditer(text))
    if not words:
        return text
    word = words[int(rng.integers(len(words)))]
    start, end = word.span()
    error = ERRORS[int(rng.integers(len(ERRORS)))]
    if error == "join":
        if text[end : end + 1] == " " and end + 1 < len(text) and text[end + 1].isalpha():
            return text[:end] + text[end + 1 :]
        error = "delete"  # the last word, or one before a mark: nothing to run together with
    i = start + int(rng.integers(end - start))
    letter = string.ascii_lowercase[int(rng.integers(26))]
    if error == "delete":
        return text[:i] + text[i + 1 :]
    if error == "insert":
        return text[:i] + letter + text[i:]
    if error == "replace":
        return text[:i] + letter + text[i + 1 :]
    j = min(i, end - 2)  # swap
    return text[:j] + text[j + 1] + text[j] + text[j + 2 :]


def with_repair(model: ConstraintInterpreter, min_edit_length: int | None, spares: bool = True) -> ConstraintInterpreter:
    """A copy of ``model`` that reads unknown words with the repair (its one-edit rule from ``min_edit_length``
    letters on; with ``spares``, a minilm model's whole-wordpiece words left as they are), or without it (``None``)."""
    on = min_edit_length is not None
    config = dataclasses.replace(model.config, repair_words=on, repair_spares_wordpieces=spares)
    copy = ConstraintInterpreter(config, model.vocabulary)
    copy.load_state_dict(model.state_dict())
    if on:
        copy.word_repair = copy.make_word_repair(min_edit_length)
    return copy.eval()


@torch.no_grad()
def threshold_mse(model: ConstraintInterpreter, source) -> float:
    """Mean (ĥ_C − h_C)² over the texts of a budgetary source, each text once (the map evaluation's MSE weighs the
    texts as its maps happen to draw them)."""
    errors = [(float(model.threshold(model.encode_text(text))[0]) - int(key[-1])) ** 2
              for key in source.keys for text in source.texts(key)]
    return float(np.mean(errors))


def changed_texts(repair: WordRepair, source, originals: dict | None = None) -> dict:
    """How many texts of ``source`` the repair changes, and (for typo'd texts) how many it gives back as written."""
    changed = restored = broken = 0
    for key in source.keys:
        for i, text in enumerate(source.texts(key)):
            tokens = tokenize(text)
            read = repair(tokens)
            changed += read != tokens
            if originals is not None:
                original = tokenize(originals[key][i])
                broken += tokens != original
                restored += tokens != original and read == original
    out = {"texts": len(source), "changed_by_repair": changed}
    if originals is not None:
        out.update(typo_changed_tokens=broken, repair_restored_exactly=restored)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model", help="an interpreter file from polco pretrain (a single model)")
    parser.add_argument("--data-dir", required=True, help="folder of the crowd-sourced JSON files")
    parser.add_argument("--maps", type=int, default=1000, help="constraint-map pairs per evaluation")
    parser.add_argument("--typos", type=int, default=1, help="errors per text")
    parser.add_argument("--copies", type=int, default=5, help="typo'd copies of each validation text")
    parser.add_argument("--min-edit-lengths", type=int, nargs="+", default=[MIN_EDIT_LENGTH],
                        help="repairs to compare, by the shortest word the one-edit rule changes")
    parser.add_argument("--seed", type=int, default=0, help="seed of the typos and of the maps")
    parser.add_argument("--sets", nargs="+", choices=SETS, default=list(SETS[:3]),
                        help="what to score: the validation texts as written, with typos, the test split, and each "
                             "test text that a repair changes, alone (on --text-maps maps), the paraphrase set")
    parser.add_argument("--text-maps", type=int, default=100, help="maps per test text for --sets test-texts")
    args = parser.parse_args()
    torch.set_num_threads(1)
    model = load_interpreter(args.model)
    kind = model.kind.value
    settings = PretrainSettings.from_dict(model.info["settings"]).resolved()
    _, val, _, _ = text_split(settings, make_text_source(kind, "train", data_dir=args.data_dir))
    rng = np.random.default_rng(args.seed)
    originals = {key: val.texts(key) for key in val.keys}
    typo_texts = {}
    for key in val.keys:
        typo_texts[key] = []
        for _ in range(args.copies):
            for text in originals[key]:
                for _ in range(args.typos):
                    text = add_typo(text, rng)
                typo_texts[key].append(text)
        originals[key] = originals[key] * args.copies
    typo_name = f"validation, {args.copies} copies with {args.typos} typo(s) each"
    sets = {"validation": val, typo_name: DictTextSource(kind, typo_texts, "train")}
    test = make_text_source(kind, "test", data_dir=args.data_dir)
    sets["test"] = test
    sets["paraphrases"] = DictTextSource(kind, json.loads((PARAPHRASES / f"{kind}.json").read_text()), "test")
    chosen = {"validation": "validation", typo_name: "typos", "test": "test", "paraphrases": "paraphrases"}
    sets = {name: source for name, source in sets.items() if chosen[name] in args.sets}
    variants = {"repair off": (None, True),
                **{f"repair on, one edit from {m} letters": (m, True) for m in args.min_edit_lengths}}
    if model.pretrained_text:  # the sentence model's whole-wordpiece words left alone (the default) or repaired too
        variants.update({f"repair on, one edit from {m} letters, every unknown word": (m, False)
                         for m in args.min_edit_lengths})
    if "test-texts" in args.sets:
        repairs = [with_repair(model, m, spares).word_repair for m, spares in variants.values() if m is not None]
        for key in test.keys:
            for text in test.texts(key):
                if any(repair(tokenize(text)) != tokenize(text) for repair in repairs):
                    sets[f"test text ({key}): {text}"] = DictTextSource(kind, {key: [text]}, "test")
    report = {"model": args.model, "kind": kind, "maps": args.maps, "seed": args.seed, "sets": {}}
    for name, source in sets.items():
        row = {}
        maps = args.text_maps if name.startswith("test text") else args.maps
        for variant, (min_edit_length, spares) in variants.items():
            start = time.perf_counter()
            copy = with_repair(model, min_edit_length, spares)
            metrics = evaluate_interpreter(copy, kind, source, n_maps=maps, seed=args.seed)
            row[variant] = {k: round(float(metrics[k]), 4) for k in ("acc", "auc", "mse")}
            if kind == "budgetary":
                row[variant]["mse_texts"] = round(threshold_mse(copy, source), 4)
            if copy.word_repair is not None:
                typo_set = source is sets.get(typo_name)
                row[variant].update(changed_texts(copy.word_repair, source, originals if typo_set else None))
                if name.startswith("test text"):
                    row[variant]["read"] = " ".join(copy.word_repair(tokenize(source.pairs()[0][1])))
            print(f"{name}, {variant}: {row[variant]} ({time.perf_counter() - start:.0f} s)", flush=True)
        report["sets"][name] = row
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
