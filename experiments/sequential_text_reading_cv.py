"""How well does a text encoder read a sequential constraint it has not seen? Text only, cross-validated.

A sequential text names three things: the trigger (or release) entity, the entity to avoid and the mode
("after" / "before"). A sequential interpreter must read all three from the text, and what it misreads on
unseen phrasings is what is left of its error (docs/INTERPRETER.md, "The trigger read-out"). Pre-training a
whole interpreter per variant and fold takes minutes; this script isolates the reading: the interpreter's
text encoder (:class:`~sb3_polco.interpreter.text_encoder.TextEncoder`) with three linear heads, fitted to the
keys of the texts, scored on held-out texts.

Repeated random sub-sampling on the **train** split only (the test split is never read): per fold,
``--val-fraction`` of every key's texts is held out (:func:`~sb3_polco.interpreter.text_source.split_texts`,
seed 1000 + fold, as ``experiments/interpreter_ensemble_cv.py``), the rest is augmented with entity
permutations as in Stage 1, and every variant is trained from the same seeds on it; with ``--seeds K > 1`` the
mean of the K models' probabilities (a deep ensemble) is scored too.

    python experiments/sequential_text_reading_cv.py --data-dir ../shared/hazardworld \
        --folds 10 --seeds 3 --out runs/text_reading_cv.json
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from sb3_polco.constraints import parse_key
from sb3_polco.interpreter.augment import augment_entity_permutations
from sb3_polco.interpreter.text_encoder import TextEncoder
from sb3_polco.interpreter.text_source import split_texts
from sb3_polco.text import Vocabulary, make_text_source
from sb3_polco.utils import atomic_write_bytes

ENTITIES = ("lava", "grass", "water")
#: name -> TextEncoder keyword arguments
VARIANTS = {
    "lstm-max": {"pooling": "max"},
    "lstm-last": {"pooling": "last"},
}


class Reader(nn.Module):
    """Text encoder + linear read-outs of the trigger, the avoided entity and the mode."""

    def __init__(self, vocab_size: int, **encoder) -> None:
        super().__init__()
        self.text = TextEncoder(vocab_size, 32, 32, **encoder)
        self.heads = nn.ModuleDict({"trigger": nn.Linear(self.text.output_dim, 3),
                                    "avoid": nn.Linear(self.text.output_dim, 3),
                                    "mode": nn.Linear(self.text.output_dim, 2)})

    def forward(self, ids: torch.Tensor) -> dict[str, torch.Tensor]:
        vector = self.text(ids)
        return {name: head(vector) for name, head in self.heads.items()}


def labelled(source) -> tuple[list[str], dict[str, torch.Tensor]]:
    """The texts of ``source`` and the class ids of their keys' trigger, avoided entity and mode."""
    texts, labels = [], {"trigger": [], "avoid": [], "mode": []}
    for key in source.keys:
        c = parse_key("sequential", key)
        for text in source.texts(key):
            texts.append(text)
            labels["trigger"].append(ENTITIES.index(c.trigger))
            labels["avoid"].append(ENTITIES.index(c.entity))
            labels["mode"].append(int(c.mode == "after"))
    return texts, {k: torch.tensor(v) for k, v in labels.items()}


def encode(vocabulary: Vocabulary, texts: list[str]) -> torch.Tensor:
    return torch.as_tensor(np.stack([vocabulary.encode(t, 64) for t in texts])).long()


def fit(model: Reader, ids, labels, epochs: int, word_dropout: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    optimizer = torch.optim.Adam(model.parameters(), lr=3e-3)
    model.train()
    for _ in range(epochs):
        order = rng.permutation(len(ids))
        for start in range(0, len(ids), 32):
            rows = order[start : start + 32]
            batch = ids[rows].clone()
            drop = torch.from_numpy(rng.random(batch.shape) < word_dropout) & (batch > Vocabulary.UNK)
            batch[drop] = Vocabulary.UNK
            out = model(batch)
            loss = sum(F.cross_entropy(out[k], labels[k][rows]) for k in out)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
    model.eval()


@torch.no_grad()
def score(models: list[Reader], ids, labels) -> dict[str, float]:
    """Accuracy of each read-out and of all three, for one model or the mean probabilities of several."""
    outs = [model(ids) for model in models]
    right = {k: torch.stack([o[k].softmax(dim=1) for o in outs]).mean(dim=0).argmax(dim=1) == labels[k]
             for k in outs[0]}
    return {**{k: v.float().mean().item() for k, v in right.items()},
            "all": (right["trigger"] & right["avoid"] & right["mode"]).float().mean().item()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data-dir", required=True)
    parser.add_argument("--folds", type=int, default=10)
    parser.add_argument("--seeds", type=int, default=3, help="training seeds per variant and fold")
    parser.add_argument("--val-fraction", type=float, default=0.2)
    parser.add_argument("--epochs", type=int, default=30)
    parser.add_argument("--word-dropout", type=float, default=0.1)
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    parser.add_argument("--out", required=True)
    args = parser.parse_args()
    torch.set_num_threads(1)

    source = make_text_source("sequential", "train", data_dir=args.data_dir, source="crowd")
    results = {name: [] for name in args.variants}
    ensembles = {name: [] for name in args.variants}  # the mean of each fold's seeds
    for fold in range(args.folds):
        fit_source, val_source = split_texts(source, args.val_fraction, 1000 + fold)
        fit_source = augment_entity_permutations(fit_source, 1000 + fold)
        fit_texts, fit_labels = labelled(fit_source)
        val_texts, val_labels = labelled(val_source)
        vocabulary = Vocabulary.build(fit_texts)
        fit_ids, val_ids = encode(vocabulary, fit_texts), encode(vocabulary, val_texts)
        for name in args.variants:
            models = []
            for seed in range(args.seeds):
                torch.manual_seed(seed)
                models.append(Reader(len(vocabulary), **VARIANTS[name]))
                fit(models[-1], fit_ids, fit_labels, args.epochs, args.word_dropout, seed)
                results[name].append({"fold": fold, "seed": seed, "n_val": len(val_texts),
                                      **score(models[-1:], val_ids, val_labels)})
            if args.seeds > 1:
                ensembles[name].append({"fold": fold, **score(models, val_ids, val_labels)})
        line = "  ".join(f"{n} {np.mean([r['all'] for r in results[n] if r['fold'] == fold]):.3f}"
                         for n in args.variants)
        print(f"fold {fold}: {len(fit_texts)} fit / {len(val_texts)} held-out texts; all three right: {line}",
              flush=True)
    def mean(rows):
        return {k: float(np.mean([r[k] for r in rows])) for k in ("trigger", "avoid", "mode", "all")}

    summary = {name: mean(rows) for name, rows in results.items()}
    if args.seeds > 1:
        summary.update({f"{name} x{args.seeds} ensemble": mean(rows) for name, rows in ensembles.items()})
    for name, s in summary.items():
        print(f"{name:22s} " + "  ".join(f"{k} {v:.3f}" for k, v in s.items()))
    atomic_write_bytes(args.out, json.dumps({"args": vars(args), "summary": summary, "runs": results,
                                             "ensembles": ensembles}, indent=1).encode())


if __name__ == "__main__":
    main()
