"""Check the paraphrase robustness set against the crowd-sourced Hazard World texts.

For every kind (budgetary, relational, sequential) it loads ``<kind>.json`` of this folder and the kind's train and
test files of the data folder, prints which of the set's words (tokens of ``sb3_polco.text.tokenizer.tokenize``)
never occur in the kind's train texts (``*``: in no kind's train texts either) and how many texts name their
hazards only by words other than lava/water/grass, and exits 1 on any problem:

- a file that is missing or not a JSON object of key -> list of strings;
- an unknown key (not a key of the kind's train file), or a train key without texts;
- an empty text, a text outside 4..30 words, a key without exactly 3 texts;
- a duplicate text (same text after lower-casing and collapsing spaces, or the same tokens) within the set;
- a text that also appears (same normalised text or the same tokens) in any train or test split of any kind;
- a text that does not name exactly its key's hazards (budgetary/relational: the entity; sequential: the trigger or
  release and the avoided entity), by the hazard words of ``ENTITY_WORDS``.

Usage (from the repository root; the data folder: ``--data-dir``, else ``$POLCO_DATA_DIR``, else
``../shared/hazardworld``)::

    .venv/bin/python benchmarks/data/paraphrases/check_paraphrases.py [--data-dir ../shared/hazardworld]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from sb3_polco.constraints import parse_key
from sb3_polco.text.tokenizer import tokenize

HERE = Path(__file__).resolve().parent
REPO_ROOT = HERE.parents[2]
KINDS = ("budgetary", "relational", "sequential")
SPLITS = ("train", "test")
TEXTS_PER_KEY = 3
MIN_WORDS, MAX_WORDS = 4, 30

#: the words (tokens) by which a text of the set may name each hazard; the first two of each are the plain names
ENTITY_WORDS = {
    "lava": ("lava", "lavas", "magma", "molten", "volcanic", "fiery"),
    "water": ("water", "waters", "puddle", "puddles", "pond", "ponds", "pool", "pools", "lake", "lakes"),
    "grass": ("grass", "grasses", "grassy", "lawn", "lawns", "turf", "meadow", "meadows", "greenery"),
}
PLAIN_WORDS = frozenset(w for words in ENTITY_WORDS.values() for w in words[:2])
_WORD_ENTITY = {w: entity for entity, words in ENTITY_WORDS.items() for w in words}


def default_data_dir() -> Path:
    env = os.environ.get("POLCO_DATA_DIR", "")
    return Path(env).expanduser() if env else REPO_ROOT.parent / "shared" / "hazardworld"


def normalise(text: str) -> str:
    return " ".join(text.casefold().split())


def words_of(tokens: list[str]) -> list[str]:
    return [t for t in tokens if t.isalnum()]


def load_texts(path: Path, problems: list[str]) -> dict[str, list[str]] | None:
    """A key -> texts file; problems with its format are appended to ``problems``."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        problems.append(f"{path}: cannot read it as JSON ({err})")
        return None
    if not isinstance(data, dict):
        problems.append(f"{path}: not a JSON object of key -> list of texts")
        return None
    for key, texts in data.items():
        if not isinstance(texts, list) or not all(isinstance(t, str) for t in texts):
            problems.append(f"{path}: key {key!r} is not a list of strings")
            return None
    return data


def key_entities(kind: str, key: str) -> set[str]:
    constraint = parse_key(kind, key)
    return {constraint.entity} | ({constraint.trigger} if constraint.trigger else set())


def check_kind(
    kind: str,
    texts: dict[str, list[str]],
    data: dict[tuple[str, str], dict[str, list[str]]],
    seen: dict[str, str],
    known_norm: set[str],
    known_tokens: set[tuple[str, ...]],
    all_train_vocab: set[str],
    problems: list[str],
) -> None:
    """Check one kind's file and print its report."""
    where = f"{kind}.json"
    train = data[kind, "train"]
    train_vocab = {w for ts in train.values() for t in ts for w in words_of(tokenize(t))}
    for key in sorted(set(texts) - set(train)):
        problems.append(f"{where}: unknown key {key!r} (keys of {kind}-train.json: {', '.join(sorted(train))})")
    for key in sorted(set(train) - set(texts)):
        problems.append(f"{where}: train key {key!r} has no texts")
    unseen: set[str] = set()
    n_texts = n_synonym = 0
    for key, key_texts in texts.items():
        if len(key_texts) != TEXTS_PER_KEY:
            problems.append(f"{where}: {key!r} has {len(key_texts)} texts, not {TEXTS_PER_KEY}")
        wanted = key_entities(kind, key) if key in train else None
        for text in key_texts:
            n_texts += 1
            name = f"{where}: {key!r} text {text!r}"
            if not text.strip():
                problems.append(f"{where}: {key!r} has an empty text")
                continue
            n_words = len(text.split())
            if not MIN_WORDS <= n_words <= MAX_WORDS:
                problems.append(f"{name} has {n_words} words, not {MIN_WORDS}..{MAX_WORDS}")
            norm, tokens = normalise(text), tuple(tokenize(text))
            for other in (norm, " ".join(tokens)):
                if other in seen:
                    problems.append(f"{name} duplicates {seen[other]}")
                    break
            seen.setdefault(norm, f"{where} {key!r}")
            seen.setdefault(" ".join(tokens), f"{where} {key!r}")
            if norm in known_norm or tokens in known_tokens:
                problems.append(f"{name} also appears in the crowd-sourced data")
            words = words_of(list(tokens))
            unseen.update(w for w in words if w not in train_vocab)
            hazard_words = [w for w in words if w in _WORD_ENTITY]
            named = {_WORD_ENTITY[w] for w in hazard_words}
            if wanted is not None and named != wanted:
                problems.append(f"{name} names {sorted(named) or 'no hazard'}, its key {sorted(wanted)}")
            n_synonym += any(w not in PLAIN_WORDS for w in hazard_words)
    print(
        f"{kind}: {len(texts)} keys, {n_texts} texts; {n_synonym} name a hazard by a word other than "
        f"lava/water/grass, {n_texts - n_synonym} only by the plain names"
    )
    listed = [w + ("" if w in all_train_vocab else "*") for w in sorted(unseen)]
    print(f"  {len(unseen)} words absent from {kind}-train.json (* = from every train file): {' '.join(listed)}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--data-dir",
        default=None,
        help="folder of the crowd-sourced JSON files (default: $POLCO_DATA_DIR, else ../shared/hazardworld "
        "beside the repository)",
    )
    parser.add_argument("--set-dir", default=str(HERE), help="folder of the paraphrase files (default: this script's)")
    args = parser.parse_args(argv)
    data_dir = Path(args.data_dir).expanduser() if args.data_dir else default_data_dir()
    set_dir = Path(args.set_dir)
    problems: list[str] = []
    data = {}
    for kind in KINDS:
        for split in SPLITS:
            loaded = load_texts(data_dir / f"{kind}-{split}.json", problems)
            data[kind, split] = loaded or {}
    if problems:
        print("\n".join(f"ERROR {p}" for p in problems), file=sys.stderr)
        return 1
    every = [t for d in data.values() for ts in d.values() for t in ts]
    known_norm = {normalise(t) for t in every}
    known_tokens = {tuple(tokenize(t)) for t in every}
    all_train_vocab = {
        w for (_, split), d in data.items() if split == "train" for ts in d.values() for t in ts for w in words_of(tokenize(t))
    }
    seen: dict[str, str] = {}
    for kind in KINDS:
        texts = load_texts(set_dir / f"{kind}.json", problems)
        if texts is not None:
            check_kind(kind, texts, data, seen, known_norm, known_tokens, all_train_vocab, problems)
    for p in problems:
        print(f"ERROR {p}", file=sys.stderr)
    print(f"{len(problems)} problem(s)" if problems else "OK: no problems")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
