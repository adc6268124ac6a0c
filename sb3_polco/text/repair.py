"""Reading misspelt and run-together words as the known words they most likely are.

Crowd-sourced constraint texts carry typos ("squres", "dnagerous"), words run together ("agrass", "donot") and
spaces slipped by one letter ("o nwater"). A word the interpreter never saw in Stage 1 is ``UNK`` to the default
text encoder and a string of odd wordpieces to the sentence model, so one typo in "lava" or "grass" can hide which
entity a constraint is about. :class:`WordRepair` rewrites such words into known ones before the text encoder reads
them; a known word, a number or a mark is never changed, so a text made of known words reads as before.

The rules, for each word the lexicon does not hold (the measurements behind them: docs/INTERPRETER.md, "Misspelt
and run-together words"):

1. an unknown word followed by another unknown word is read as their concatenation when that is a known word or
   two known words (a space slipped: ``o nwater`` -> ``on water``);
2. an unknown word that is two known words written together is split (``agrass`` -> ``a grass``; of several
   splits, the one whose shorter part is longest, then the more frequent words);
3. an unknown word of at least ``min_edit_length`` letters one edit away from known words (a letter deleted,
   inserted, replaced, or two neighbours swapped; Damerau's single-error typos) is read as the most frequent of
   them (``squres`` -> ``squares``). Shorter words are left alone: at three or four letters one edit joins
   unrelated words ("hot" -> "not", "just" -> "must").

Rule 3 also reads a misspelt number word as its number when the vocabulary holds it (``threee`` -> ``three``,
which the tokeniser writes ``3``); rules 1 and 2 join and split known words only, so that no number appears out of
a word ("anyone" is not "any 1"). Anything else stays as it was (the encoder reads it as unknown, as without the
repair).

A text encoder that reads more words than the lexicon holds (the sentence model reads "though", "puddle" or
"magma", none of which a train text has) names them ``readable``: rules 2 and 3 leave a readable word as it is
(without it they read "though" as "through" and "paces" as "spaces"). Rule 1 still joins two unknown neighbours
into known words: that the joined letters are known words is the stronger evidence ("o nwater").
"""

from __future__ import annotations

import string
from collections.abc import Iterable, Sequence

from sb3_polco.text.tokenizer import NUMBER_WORD_TOKENS, ORDINAL_MARK, PUNCTUATION

#: the shortest unknown word read as a known one a single edit away
MIN_EDIT_LENGTH = 5
_LETTERS = string.ascii_lowercase


def _is_word(token: str) -> bool:
    return token not in PUNCTUATION and not token.isdigit()


def single_edits(word: str) -> set[str]:
    """Every string one deletion, insertion, replacement or swap of two neighbouring letters away from ``word``.

    :param word: a lower-case word
    """
    splits = [(word[:i], word[i:]) for i in range(len(word) + 1)]
    deletes = {a + b[1:] for a, b in splits if b}
    swaps = {a + b[1] + b[0] + b[2:] for a, b in splits if len(b) > 1}
    replaces = {a + c + b[1:] for a, b in splits if b for c in _LETTERS}
    inserts = {a + c + b for a, b in splits for c in _LETTERS}
    return (deletes | swaps | replaces | inserts) - {word}


class WordRepair:
    """Rewrite the unknown words of a token list into known words (see the module docstring for the rules).

    :param known: the known tokens, most frequent first (e.g. an interpreter's vocabulary)
    :param min_edit_length: the shortest unknown word that rule 3 (one edit) may change
    :param readable: words the text encoder reads as they are although ``known`` lacks them; rules 2 and 3 leave
        them alone, and no repair gives one
    """

    def __init__(self, known: Iterable[str], min_edit_length: int = MIN_EDIT_LENGTH,
                 readable: Iterable[str] = ()) -> None:
        if min_edit_length < 1:
            raise ValueError(f"min_edit_length must be >= 1, got {min_edit_length}")
        self.min_edit_length = min_edit_length
        self.readable = frozenset(readable)
        #: known token -> frequency rank (0: the most frequent)
        self.rank: dict[str, int] = {}
        for token in known:
            self.rank.setdefault(token, len(self.rank))
        # the number words whose digits are known, ranked as their rarest token (rule 3 only)
        self._numbers = {w: t for w, t in NUMBER_WORD_TOKENS.items() if all(x in self.rank for x in t)}
        self._number_rank = {w: max(self.rank[x] for x in t) for w, t in self._numbers.items()}
        self._words: dict[str, tuple[str, ...]] = {}

    def _split(self, word: str) -> tuple[str, str] | None:
        """Two known words that ``word`` is written together from, or ``None``."""
        splits = [(word[:i], word[i:]) for i in range(1, len(word)) if self._part(word[:i]) and self._part(word[i:])]
        if not splits:
            return None
        return max(splits, key=lambda ab: (min(len(ab[0]), len(ab[1])), -self.rank[ab[0]] - self.rank[ab[1]]))

    def _part(self, word: str) -> bool:
        """Whether ``word`` may be one of the two words of a split: known, and a word of texts, not the tokeniser's
        ordinal mark ("forth" is not "for th")."""
        return word in self.rank and word != ORDINAL_MARK

    def _joined(self, word: str) -> tuple[str, ...] | None:
        """``word`` itself if known, else the two known words it splits into, else ``None``."""
        return (word,) if word in self.rank else self._split(word)

    def _one_edit(self, word: str) -> tuple[str, ...] | None:
        """The tokens of the most frequent known word (or number word) one edit from ``word``, or ``None``."""
        near = [w for w in single_edits(word) if w in self.rank or w in self._numbers]
        if not near:
            return None
        best = min(near, key=lambda w: (self.rank.get(w, self._number_rank.get(w)), w))
        return self._numbers.get(best, (best,))

    def word(self, word: str) -> tuple[str, ...]:
        """The reading of one token: itself if known or readable (or a number or mark), else by rules 2 and 3, else
        itself.

        :param word: a token from :func:`~sb3_polco.text.tokenize`
        """
        if word in self.rank or word in self.readable or not _is_word(word):
            return (word,)
        found = self._words.get(word)
        if found is None:
            found = self._repair(word)
            self._words[word] = found
        return found

    def _repair(self, word: str) -> tuple[str, ...]:
        split = self._split(word)
        if split is not None:
            return split
        if len(word) >= self.min_edit_length:
            return self._one_edit(word) or (word,)
        return (word,)

    def __call__(self, tokens: Sequence[str]) -> list[str]:
        """The tokens with every unknown word read by the rules (a list of the same tokens if all are known).

        :param tokens: tokens from :func:`~sb3_polco.text.tokenize`
        """
        out: list[str] = []
        i = 0
        while i < len(tokens):
            token = tokens[i]
            if i + 1 < len(tokens) and self._unknown(token) and self._unknown(tokens[i + 1]):
                joined = self._joined(token + tokens[i + 1])
                if joined is not None:
                    out += joined
                    i += 2
                    continue
            out += self.word(token)
            i += 1
        return out

    def _unknown(self, token: str) -> bool:
        return _is_word(token) and token not in self.rank

    def __repr__(self) -> str:
        readable = f", {len(self.readable)} readable words" if self.readable else ""
        return f"WordRepair({len(self.rank)} known words{readable}, min_edit_length={self.min_edit_length})"
