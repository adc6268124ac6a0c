"""Entity-permutation augmentation of the Stage-1 training texts.

On held-out sentences the sequential interpreter mostly fails by reading the wrong entity as the trigger
(docs/INTERPRETER.md): with 15 keys and ~15 sentences each, "which hazard is named where" is confounded
with "which hazards are named at all". Swapping the hazards of a sentence consistently (every lava word
becomes a water word and so on) and relabelling its key the same way gives sentences whose structure is
unchanged while the entities move, so the model has to read the structure ("after X, avoid Y").

Which words name which hazard is learned from the fitting texts themselves, never from a hand-written
list: a word is an entity word of hazard ``e`` when at least ``purity`` of the texts containing it belong
to keys that involve ``e``, no other hazard reaches that share, and that share is significant (a binomial
tail below ``max_p_value`` given how many texts involve ``e`` at all: in sequential texts 60% of keys involve
lava, so "already" in three lava texts is chance). A text is permuted only if the hazards
its entity words name are exactly the hazards of its key, so a sentence with a misspelt or unknown hazard
word (which would keep its old meaning under a new label) is left as it is.
"""

from __future__ import annotations

import itertools
import math
import re
from collections import Counter
from collections.abc import Mapping

import numpy as np

from sb3_polco.constraints import ENTITIES, all_keys, parse_key
from sb3_polco.interpreter.text_source import DictTextSource
from sb3_polco.text import TextSource

#: the tokenizer's word tokens (letters only; sb3_polco.text.tokenizer)
_WORD = re.compile(r"[^\W\d_]+")


def key_entities(kind: str, key: str) -> frozenset[str]:
    """The hazards a key involves: its entity, and for sequential keys also the trigger."""
    constraint = parse_key(kind, key)
    return frozenset(e for e in (constraint.entity, constraint.trigger) if e is not None)


def permuted_key(kind: str, key: str, mapping: Mapping[str, str]) -> str:
    """``key`` with its hazards renamed by ``mapping`` (e.g. ``alavagrass`` -> ``awatergrass``)."""
    constraint = parse_key(kind, key)
    if constraint.kind.is_sequential:
        return ("a" if constraint.mode == "after" else "b") + mapping[constraint.trigger] + mapping[constraint.entity]
    return mapping[constraint.entity] + key[len(constraint.entity):]


def binomial_tail(k: int, n: int, p: float) -> float:
    """P(X >= k) for X ~ Binomial(n, p)."""
    return min(1.0, sum(math.comb(n, i) * p**i * (1 - p) ** (n - i) for i in range(k, n + 1)))


def entity_lexicon(texts: Mapping[str, list[str]], kind: str, purity: float = 0.85,
                   max_p_value: float = 1e-3) -> dict[str, Counter]:
    """Hazard -> counts (texts containing it) of the words that name it, learned from ``key -> texts``.

    :param texts: the fitting texts (never validation or test texts)
    :param kind: their constraint kind
    :param purity: least share of a word's texts whose key involves the hazard (below 1: the dataset has
        mislabelled texts)
    :param max_p_value: largest binomial tail of that share under "the word is unrelated to hazards"
    """
    containing: Counter = Counter()
    with_entity: dict[str, Counter] = {e: Counter() for e in ENTITIES}
    n_texts, n_with = 0, Counter()
    for key, values in texts.items():
        entities = key_entities(kind, key)
        for text in values:
            words = {w.lower() for w in _WORD.findall(text)}
            containing.update(words)
            n_texts += 1
            for e in entities:
                with_entity[e].update(words)
                n_with[e] += 1
    lexicon: dict[str, Counter] = {e: Counter() for e in ENTITIES}
    for word, n in containing.items():
        pure = [e for e in ENTITIES if with_entity[e][word] >= purity * n]
        if len(pure) == 1:
            e = pure[0]
            if binomial_tail(with_entity[e][word], n, n_with[e] / n_texts) <= max_p_value:
                lexicon[e][word] = n
    return lexicon


def _word_entity(lexicon: Mapping[str, Counter]) -> dict[str, str]:
    """Entity word -> the hazard it names."""
    return {w: e for e, words in lexicon.items() for w in words}


def _named_entities(text: str, word_entity: Mapping[str, str]) -> set[str]:
    return {word_entity[w.lower()] for w in _WORD.findall(text) if w.lower() in word_entity}


def permute_text(text: str, mapping: Mapping[str, str], lexicon: Mapping[str, Counter],
                 rng: np.random.Generator) -> str:
    """``text`` with each entity word replaced by a word of its hazard's image under ``mapping``.

    The replacement is drawn from the target hazard's lexicon in proportion to its counts, so synonyms
    ("magma", "puddle") travel too; the first letter's case is kept.
    """
    word_entity = _word_entity(lexicon)
    choices = {e: (list(words), np.array(list(words.values()), dtype=float)) for e, words in lexicon.items()}

    def replace(match: re.Match) -> str:
        word = match.group(0)
        entity = word_entity.get(word.lower())
        if entity is None:
            return word
        target = mapping[entity]
        if target == entity:
            return word
        words, counts = choices[target]
        new = words[int(rng.choice(len(words), p=counts / counts.sum()))]
        return new.capitalize() if word[0].isupper() else new

    return _WORD.sub(replace, text)


def mislabelled_texts(source: TextSource) -> list[tuple[str, str]]:
    """``(key, text)`` of the texts that name hazards, none of them their key's, by the entity words learned from
    ``source`` itself (:func:`entity_lexicon`): e.g. "Never get within three squares of a water" filed under
    ``grass3``. A text that also names its key's hazard ("the grass is safe, but do not walk on water more than
    twice") and a text that names no entity word (a synonym, a misspelling) are never among them.

    :param source: the fitting texts
    """
    texts = {key: source.texts(key) for key in source.keys}
    word_entity = _word_entity(entity_lexicon(texts, source.kind))
    return [(key, text) for key, values in texts.items() for text in values
            if (named := _named_entities(text, word_entity)) and not named & key_entities(source.kind, key)]


def drop_mislabelled(source: TextSource) -> DictTextSource:
    """``source`` without its :func:`mislabelled_texts`: Stage 1 supervises a text with its key's mask, so a text
    about water under a grass key teaches that its words mean grass (a word seen only there, e.g. "ever", then
    carries the wrong hazard into every test text that has it). A key keeps at least one text.

    :param source: the fitting texts
    """
    wrong = set(mislabelled_texts(source))
    out = {}
    for key in source.keys:
        kept = [text for text in source.texts(key) if (key, text) not in wrong]
        out[key] = kept or list(source.texts(key))
    return DictTextSource(source.kind, out, source.split)


def augment_entity_permutations(source: TextSource, seed: int) -> DictTextSource:
    """``source``'s texts plus, for each text, its images under every non-identity hazard permutation.

    Texts whose entity words do not name exactly their key's hazards are kept but not permuted. Only the
    hazards some word was found for are permuted (none when fewer than two). An augmented text identical to
    an existing text of its new key is dropped. Deterministic for ``seed``.

    :param source: the fitting texts
    :param seed: seed of the synonym draws
    :return: a source over the same keys as the permuted ones (all valid keys of the kind)
    """
    kind = source.kind
    texts = {key: source.texts(key) for key in source.keys}
    lexicon = entity_lexicon(texts, kind)
    # Hazards no word was found for (too few texts) stay where they are.
    named = [e for e in ENTITIES if lexicon[e]]
    word_entity = _word_entity(lexicon)
    rng = np.random.default_rng([seed, 11])
    known = set(all_keys(kind))
    out: dict[str, list[str]] = {key: list(values) for key, values in texts.items()}
    permutations = [{**{e: e for e in ENTITIES}, **dict(zip(named, p, strict=True))}
                    for p in itertools.permutations(named)][1:]
    for key, values in texts.items():
        hazards = key_entities(kind, key)
        for text in values:
            if _named_entities(text, word_entity) != hazards:
                continue
            for mapping in permutations:
                new_key = permuted_key(kind, key, mapping)
                if new_key not in known:
                    continue
                new_text = permute_text(text, mapping, lexicon, rng)
                bucket = out.setdefault(new_key, [])
                if new_text not in bucket:
                    bucket.append(new_text)
    return DictTextSource(kind, out, source.split)
