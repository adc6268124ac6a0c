"""The rule-based baseline interpreter of POLCO's appendix A.2: naive Bayes over word–label counts.

For every component of a constraint (the avoided entity; the budget h_C, the distance d, or the
trigger and the mode) a multinomial naive Bayes classifier is fitted on the train split:

    log P(c | x) = log P(c) + Σ_{w in x} log P(w | c) + const,
    P(c) = (N_c + α) / (N + α K),    P(w | c) = (n_{w,c} + α) / (Σ_w' n_{w',c} + α |V|),

with Laplace smoothing α (1 by default), K classes and |V| the training vocabulary; words never
seen in training are ignored. The predicted key is the valid key (``all_keys(kind)``) with the
highest sum of component log posteriors, which is the per-component argmax except where that
would give an invalid key (a "before" constraint whose release is the avoided entity).

Nothing here is a keyword rule: the only knowledge is the counts.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable
from typing import Any

from sb3_polco.constraints import Constraint, Kind, all_keys, parse_key
from sb3_polco.text.tokenizer import is_word, tokenize


def features(text: str, ngrams: int = 1) -> list[str]:
    """The NB features of a text: its word tokens (punctuation dropped), plus word n-grams up to ``ngrams``.

    :param text: the constraint text
    :param ngrams: 1 = bag of words (the paper's baseline); 2 also counts adjacent word pairs
    """
    words = [t for t in tokenize(text) if is_word(t)]
    out = list(words)
    for n in range(2, ngrams + 1):
        out += [" ".join(words[i : i + n]) for i in range(len(words) - n + 1)]
    return out


class NaiveBayes:
    """Multinomial naive Bayes with Laplace smoothing over a fixed class list.

    :param classes: the class labels (JSON-safe: str or int)
    :param alpha: Laplace smoothing constant
    """

    def __init__(self, classes: Iterable[Any], alpha: float = 1.0) -> None:
        self.classes = list(classes)
        self.alpha = float(alpha)
        self.class_counts = [0] * len(self.classes)
        self.word_counts: dict[str, list[int]] = {}
        self._totals: list[int] | None = None  # words counted per class, cached between predictions

    def add(self, words: Iterable[str], label: Any) -> None:
        """Count one training text.

        :param words: its features
        :param label: its class
        """
        c = self.classes.index(label)
        self._totals = None
        self.class_counts[c] += 1
        for word in words:
            self.word_counts.setdefault(word, [0] * len(self.classes))[c] += 1

    def log_posterior(self, words: Iterable[str]) -> dict[Any, float]:
        """Normalised log P(class | words).

        :param words: the features of a text (unknown ones are ignored)
        """
        k, a = len(self.classes), self.alpha
        n_docs = sum(self.class_counts)
        if self._totals is None:
            self._totals = [sum(counts[c] for counts in self.word_counts.values()) for c in range(k)]
        totals = self._totals
        vocab = len(self.word_counts)
        scores = [math.log((self.class_counts[c] + a) / (n_docs + a * k)) for c in range(k)]
        for word in words:
            counts = self.word_counts.get(word)
            if counts is None:
                continue
            for c in range(k):
                scores[c] += math.log((counts[c] + a) / (totals[c] + a * vocab))
        top = max(scores)
        log_z = top + math.log(sum(math.exp(s - top) for s in scores))
        return {label: s - log_z for label, s in zip(self.classes, scores, strict=True)}

    def to_dict(self) -> dict:
        """JSON-safe counts."""
        return {
            "classes": list(self.classes),
            "alpha": self.alpha,
            "class_counts": list(self.class_counts),
            "word_counts": {w: list(c) for w, c in self.word_counts.items()},
        }

    @classmethod
    def from_dict(cls, data: dict) -> NaiveBayes:
        """Rebuild from :meth:`to_dict`.

        :param data: the dict
        """
        model = cls(data["classes"], data["alpha"])
        model.class_counts = [int(c) for c in data["class_counts"]]
        model.word_counts = {w: [int(x) for x in c] for w, c in data["word_counts"].items()}
        return model


class RuleBasedInterpreter:
    """Naive-Bayes constraint interpreter, the rule-based baseline of POLCO (Yang et al., 2021, appendix A.2).

    Usage: ``RuleBasedInterpreter().fit(CrowdTextSource("budgetary", "train"))`` then
    :meth:`predict_constraint`, :meth:`predict_key` or :meth:`predict_budget` on any text.

    :param alpha: Laplace smoothing constant
    :param ngrams: 1 = bag of words as in the paper; 2 adds word bigrams (a cheap variant that
        can tell "after lava, avoid water" from "after water, avoid lava" a little better)
    """

    def __init__(self, alpha: float = 1.0, ngrams: int = 1) -> None:
        if alpha <= 0:
            raise ValueError(f"alpha must be > 0, got {alpha}")
        if ngrams < 1:
            raise ValueError(f"ngrams must be >= 1, got {ngrams}")
        self.alpha = float(alpha)
        self.ngrams = int(ngrams)
        self.kind: str | None = None
        self.models: dict[str, NaiveBayes] = {}

    # --- training -------------------------------------------------------------------------
    def fit(self, source_or_pairs, kind: str | None = None) -> RuleBasedInterpreter:
        """Count words per label.

        :param source_or_pairs: a text source (anything with ``pairs()`` and ``kind``), or an
            iterable of ``(key, text)`` pairs
        :param kind: the constraint kind; taken from the source when omitted
        :return: ``self``
        """
        if hasattr(source_or_pairs, "pairs"):
            kind = kind or source_or_pairs.kind
            pairs = source_or_pairs.pairs()
        else:
            pairs = list(source_or_pairs)
        if kind is None:
            raise ValueError("fit() needs kind= when given (key, text) pairs")
        self.kind = kind = Kind(kind)
        constraints = [parse_key(kind, k) for k in all_keys(kind)]
        self.models = {
            name: NaiveBayes(sorted({getattr(c, name) for c in constraints}), self.alpha) for name in kind.components
        }
        if not pairs:
            raise ValueError("fit() got no training texts")
        for key, text in pairs:
            truth = parse_key(kind, key)
            words = features(text, self.ngrams)
            for name, model in self.models.items():
                model.add(words, getattr(truth, name))
        return self

    # --- prediction -----------------------------------------------------------------------
    def _check_fitted(self) -> None:
        if self.kind is None:
            raise RuntimeError("RuleBasedInterpreter is not fitted; call fit() first")

    def log_posteriors(self, text: str) -> dict[str, dict[Any, float]]:
        """Per component, the normalised log posterior of each value.

        :param text: a constraint text
        """
        self._check_fitted()
        words = features(text, self.ngrams)
        return {name: model.log_posterior(words) for name, model in self.models.items()}

    def predict_key(self, text: str) -> str:
        """The most probable valid dataset key (ties: the first in ``all_keys(kind)`` order).

        :param text: a constraint text
        """
        post = self.log_posteriors(text)
        best_key, best = None, -math.inf
        for key in all_keys(self.kind):
            truth = parse_key(self.kind, key)
            score = sum(post[name][getattr(truth, name)] for name in self.models)
            if score > best:
                best_key, best = key, score
        return best_key

    def predict_constraint(self, text: str) -> Constraint:
        """The predicted :class:`~sb3_polco.constraints.Constraint`.

        :param text: a constraint text
        """
        return parse_key(self.kind, self.predict_key(text))

    def predict_budget(self, text: str) -> float:
        """The predicted h_C: the budget for budgetary/lavawall, always 0 for relational and sequential (as in the env).

        :param text: a constraint text
        """
        return float(self.predict_constraint(text).budget)

    def evaluate(self, source_or_pairs) -> dict[str, float]:
        """Accuracy of the key and of every component on labelled texts.

        :param source_or_pairs: a text source or ``(key, text)`` pairs of the same kind
        :return: ``{"key": acc, "entity": acc, ...}`` and ``"n"``, the number of texts
        """
        self._check_fitted()
        pairs = source_or_pairs.pairs() if hasattr(source_or_pairs, "pairs") else list(source_or_pairs)
        hits = Counter()
        for key, text in pairs:
            truth, pred = parse_key(self.kind, key), self.predict_constraint(text)
            hits["key"] += pred == truth
            for name in self.models:
                hits[name] += getattr(pred, name) == getattr(truth, name)
        out = {name: hits[name] / len(pairs) for name in ("key", *self.models)}
        out["n"] = len(pairs)
        return out

    # --- persistence ----------------------------------------------------------------------
    def to_dict(self) -> dict:
        """JSON-safe state (str/int/float/lists/dicts only)."""
        self._check_fitted()
        return {
            "kind": self.kind.value,
            "alpha": self.alpha,
            "ngrams": self.ngrams,
            "models": {name: model.to_dict() for name, model in self.models.items()},
        }

    @classmethod
    def from_dict(cls, data: dict) -> RuleBasedInterpreter:
        """Rebuild a fitted interpreter from :meth:`to_dict`.

        :param data: the dict
        """
        model = cls(alpha=data["alpha"], ngrams=data["ngrams"])
        model.kind = Kind(data["kind"])
        model.models = {name: NaiveBayes.from_dict(d) for name, d in data["models"].items()}
        if set(model.models) != set(model.kind.components):
            raise ValueError(f"a {model.kind} interpreter needs components {model.kind.components}")
        return model
