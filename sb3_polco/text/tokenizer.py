"""Tokenisation of constraint texts, the hashing encoder the env uses and the interpreter's vocabulary.

Two encoders share one tokeniser (:func:`tokenize`):

- :class:`HashingTokenizer` turns a text into a fixed-length vector of hash-bucket ids. The
  environment puts this vector into the observation, so the observation space
  (``Box(0, N_BUCKETS - 1, (MISSION_LENGTH,), int64)``) never depends on a data folder or a
  vocabulary.
- :class:`Vocabulary` maps the tokens of the training texts to dense ids (``PAD`` = 0,
  ``UNK`` = 1) for the interpreter's embedding table, and translates the env's hash-bucket ids
  to those dense ids (:meth:`Vocabulary.bucket_lookup_table`).

Tokenisation decisions (see :func:`tokenize`): lower case; words, numbers and the sentence
punctuation ``. , ; : ! ?`` are tokens, every other character separates tokens; English
contractions are expanded (``don't``/``dont`` -> ``do not``); number words become digits
(``three`` -> ``3``), ``twice``/``thrice`` -> ``2 times``/``3 times``; ordinals become a digit
plus ``th`` (``3rd``/``third`` -> ``3 th``).
"""

from __future__ import annotations

import re
import warnings
import zlib
from collections import Counter
from collections.abc import Iterable, Sequence

import numpy as np

#: Number of token slots in the env's mission observation (texts in the dataset have <= ~45 words).
MISSION_LENGTH = 64
#: Number of hash buckets; id 0 is padding, so token ids lie in ``1 .. N_BUCKETS - 1``.
N_BUCKETS = 16384

PUNCTUATION = frozenset(".,;:!?")

# Cardinals up to twenty: the budgets and distances of the benchmark are 0..5, but texts also say
# "six or more is dangerous" or "keep ten squares", and a word list is the only way to see those.
_CARDINALS = (
    *("zero", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten"),
    *("eleven", "twelve", "thirteen", "fourteen", "fifteen", "sixteen", "seventeen", "eighteen", "nineteen", "twenty"),
)
_NUMBER_WORDS = {word: str(n) for n, word in enumerate(_CARDINALS)}
# "first" and "second" are left alone on purpose: in these texts they mostly mean "beforehand" and
# a unit of time, and mapping them would blur the sequential ("first touch grass") constraints.
_ORDINALS = ("third", "fourth", "fifth", "sixth", "seventh", "eighth", "ninth", "tenth")
_ORDINAL_WORDS = {w: str(n) for n, w in enumerate(_ORDINALS, start=3)}
_ORDINAL_SUFFIXES = frozenset(("st", "nd", "rd", "th"))
#: the token an ordinal's number is followed by ("3rd" -> "3", "th"); it is not a word of the text
ORDINAL_MARK = "th"
# Multiplicatives are unambiguous counts. "once" is not: "once you touch grass" is a conjunction,
# which matters for sequential constraints, so it stays a word.
_MULTIPLICATIVES = {"twice": ("2", "times"), "thrice": ("3", "times")}

# Contractions written without the apostrophe (a frequent spelling in crowd-sourced text). Only
# forms that are not ordinary English words otherwise ("cant" and "wont" rarely are) are listed.
_BARE_NEGATIONS = {
    "dont": ("do", "not"),
    "doesnt": ("does", "not"),
    "didnt": ("did", "not"),
    "cant": ("can", "not"),
    "cannot": ("can", "not"),
    "wont": ("will", "not"),
    "isnt": ("is", "not"),
    "arent": ("are", "not"),
    "wasnt": ("was", "not"),
    "werent": ("were", "not"),
    "shouldnt": ("should", "not"),
    "wouldnt": ("would", "not"),
    "couldnt": ("could", "not"),
    "mustnt": ("must", "not"),
    "havent": ("have", "not"),
    "hasnt": ("has", "not"),
    "hadnt": ("had", "not"),
}
# "can't" splits as "ca" + "n't", "won't" as "wo" + "n't".
_IRREGULAR_NT = {"wo": "will", "ca": "can", "sha": "shall", "ai": "is"}
_CLITICS = {"'m": " am", "'re": " are", "'ve": " have", "'ll": " will", "'d": " would"}

#: the number words :func:`tokenize` writes as digits, and their tokens ("three" -> ("3",), "twice" -> ("2", "times"))
NUMBER_WORD_TOKENS: dict[str, tuple[str, ...]] = {**{w: (n,) for w, n in _NUMBER_WORDS.items()}, **_MULTIPLICATIVES}

_APOSTROPHES = re.compile(r"[\u2018\u2019\u02bc`\u00b4]")
_NT = re.compile(r"\b(\w+)n't\b")
_CLITIC = re.compile(r"(?<=\w)('m|'re|'ve|'ll|'d)\b")
# "'s" is a possessive ("the agent's") or "is"/"has" ("it's"); neither carries constraint meaning.
_POSSESSIVE = re.compile(r"(?<=\w)'s\b")
# Words (unicode letters), runs of digits, and single punctuation marks.
_TOKEN = re.compile(r"[^\W\d_]+|\d+|[.,;:!?]")


def tokenize(text: str) -> list[str]:
    """Split a constraint text into normalised tokens.

    The rules, in order:

    1. lower case; curly quotes and backticks are read as apostrophes;
    2. contractions are expanded: ``don't``/``dont``/``do not`` all give ``do not``,
       ``can't``/``cannot`` give ``can not``, ``won't`` gives ``will not``, ``you're`` gives
       ``you are``; a possessive or ``'s`` is dropped;
    3. tokens are runs of letters, runs of digits and the marks ``. , ; : ! ?`` (one token per
       mark, repeats such as ``!!!`` collapse into one); everything else, including hyphens,
       slashes, quotes and brackets, only separates tokens (``five-times`` -> ``5 times``);
    4. numbers: ``zero`` .. ``twenty`` become digits (``three`` == ``3``); ``twice`` and
       ``thrice`` become ``2 times`` and ``3 times``; ordinals become a number and ``th``
       (``3rd`` == ``third`` -> ``3 th``; ``first``/``second`` stay words). ``once``, ``no``,
       ``none`` and ``a`` are not numbers here (they are also a conjunction, a negation and an
       article).

    :param text: the constraint text
    :return: the tokens; empty when the text has no letters, digits or punctuation
    """
    text = _APOSTROPHES.sub("'", text.lower())
    text = _NT.sub(lambda m: f"{_IRREGULAR_NT.get(m.group(1), m.group(1))} not", text)
    text = _CLITIC.sub(lambda m: _CLITICS[m.group(1)], text)
    text = _POSSESSIVE.sub("", text)
    tokens: list[str] = []
    for raw in _TOKEN.findall(text):
        if raw in PUNCTUATION:
            if not tokens or tokens[-1] != raw:
                tokens.append(raw)
        elif raw in _ORDINAL_SUFFIXES and tokens and tokens[-1].isdigit():
            tokens.append(ORDINAL_MARK)  # "3rd" was split into "3", "rd"
        elif raw in _NUMBER_WORDS:
            tokens.append(_NUMBER_WORDS[raw])
        elif raw in _ORDINAL_WORDS:
            tokens += [_ORDINAL_WORDS[raw], ORDINAL_MARK]
        elif raw in _MULTIPLICATIVES:
            tokens += _MULTIPLICATIVES[raw]
        elif raw in _BARE_NEGATIONS:
            tokens += _BARE_NEGATIONS[raw]
        elif raw.isdigit():
            tokens.append(str(int(raw)))  # "05" == "5"
        else:
            tokens.append(raw)
    return tokens


def is_word(token: str) -> bool:
    """Whether a token is a word or number rather than punctuation.

    :param token: a token from :func:`tokenize`
    """
    return token not in PUNCTUATION


def _checked_tokens(text: str) -> list[str]:
    tokens = tokenize(text)
    if not any(is_word(t) for t in tokens):
        raise ValueError(f"constraint text {text!r} has no words to encode")
    return tokens


def _fit(ids: Sequence[int], max_length: int, text: str) -> np.ndarray:
    """Pad with 0 or truncate (warning) to ``max_length``."""
    if len(ids) > max_length:
        warnings.warn(
            f"constraint text has {len(ids)} tokens, more than max_length={max_length}; it is truncated: {text[:60]!r}..."
        )
        ids = ids[:max_length]
    out = np.zeros(max_length, dtype=np.int64)
    out[: len(ids)] = ids
    return out


def stable_hash(token: str) -> int:
    """CRC-32 of the token's UTF-8 bytes: the same in every process and on every machine.

    Python's ``hash()`` is salted per process (``PYTHONHASHSEED``), so it cannot be used for ids
    that are stored in observations, replay buffers or saved models.

    :param token: a token
    """
    return zlib.crc32(token.encode("utf-8"))


def bucket_id(token: str, n_buckets: int = N_BUCKETS) -> int:
    """The hash-bucket id of a token, in ``1 .. n_buckets - 1`` (0 is padding).

    :param token: a token
    :param n_buckets: number of buckets, including the padding id 0
    """
    return 1 + stable_hash(token) % (n_buckets - 1)


#: mission vector (its bytes) -> the tokens it encodes, for every text this process encoded (see :func:`mission_tokens`)
_MISSION_TOKENS: dict[bytes, tuple[str, ...]] = {}
_MISSION_MEMORY = 100_000  # texts remembered before the oldest half is dropped (synthetic texts are many)


def _remember(ids: np.ndarray, tokens: Sequence[str]) -> None:
    if len(_MISSION_TOKENS) >= _MISSION_MEMORY:
        for key in list(_MISSION_TOKENS)[: _MISSION_MEMORY // 2]:
            del _MISSION_TOKENS[key]
    _MISSION_TOKENS[np.ascontiguousarray(ids, dtype=np.int64).tobytes()] = tuple(tokens)


def mission_tokens(mission: np.ndarray) -> tuple[str, ...] | None:
    """The tokens of a mission observation, if a :class:`HashingTokenizer` of this process encoded it.

    The hash buckets cannot be inverted (unknown words share buckets), so a text encoder that reads words
    it was never trained on (``text_encoder="minilm"``) looks the words up here: every text an env of this
    process put into an observation is remembered. A mission made elsewhere (another process, a file) is
    ``None``; :meth:`HashingTokenizer.encode` of its text in this process makes it known.

    :param mission: one ``mission`` observation, (max_length,) hash-bucket ids
    :return: the tokens (:func:`tokenize`, truncated to the mission's length), or ``None``
    """
    return _MISSION_TOKENS.get(np.ascontiguousarray(mission, dtype=np.int64).tobytes())


class HashingTokenizer:
    """Encode a text as a fixed-length vector of hash-bucket ids (no vocabulary needed).

    Every text encoded is remembered for :func:`mission_tokens`.

    :param max_length: number of token slots; longer texts are truncated with a warning
    :param n_buckets: number of ids including padding 0; token ids are ``1 + crc32(token) % (n_buckets - 1)``
    """

    def __init__(self, max_length: int = MISSION_LENGTH, n_buckets: int = N_BUCKETS) -> None:
        if max_length < 1:
            raise ValueError(f"max_length must be >= 1, got {max_length}")
        if n_buckets < 2:
            raise ValueError(f"n_buckets must be >= 2 (0 is padding), got {n_buckets}")
        self.max_length = max_length
        self.n_buckets = n_buckets

    def token_ids(self, tokens: Iterable[str]) -> np.ndarray:
        """Bucket ids of already tokenised text, without padding or truncation.

        :param tokens: tokens, e.g. from :func:`tokenize`
        :return: int64 array of ids in ``1 .. n_buckets - 1``
        """
        return np.array([bucket_id(t, self.n_buckets) for t in tokens], dtype=np.int64)

    def encode(self, text: str) -> np.ndarray:
        """Encode a text.

        :param text: the constraint text; ``ValueError`` (naming it) if it has no words
        :return: int64 array of shape ``(max_length,)``, 0-padded
        """
        tokens = _checked_tokens(text)
        ids = _fit(self.token_ids(tokens).tolist(), self.max_length, text)
        _remember(ids, tokens[: self.max_length])
        return ids

    __call__ = encode

    def to_dict(self) -> dict:
        """JSON-safe settings (there is no learned state)."""
        return {"max_length": self.max_length, "n_buckets": self.n_buckets}

    @classmethod
    def from_dict(cls, data: dict) -> HashingTokenizer:
        """Rebuild from :meth:`to_dict`.

        :param data: the dict
        """
        return cls(max_length=int(data["max_length"]), n_buckets=int(data["n_buckets"]))

    def __repr__(self) -> str:
        return f"HashingTokenizer(max_length={self.max_length}, n_buckets={self.n_buckets})"


class Vocabulary:
    """Dense token ids for the interpreter's embedding table, built from the training texts.

    Ids: ``PAD`` = 0, ``UNK`` = 1, then the known tokens by decreasing training frequency (ties in
    alphabetical order), so the same texts always give the same ids.

    :param tokens: the known tokens in id order, starting at id 2 (without the PAD/UNK symbols)
    """

    PAD = 0
    UNK = 1
    PAD_TOKEN = "<pad>"
    UNK_TOKEN = "<unk>"

    def __init__(self, tokens: Sequence[str]) -> None:
        tokens = list(tokens)
        if len(set(tokens)) != len(tokens):
            raise ValueError("vocabulary tokens must be unique")
        if {self.PAD_TOKEN, self.UNK_TOKEN} & set(tokens):
            raise ValueError(f"{self.PAD_TOKEN} and {self.UNK_TOKEN} are reserved and implicit")
        self.itos: list[str] = [self.PAD_TOKEN, self.UNK_TOKEN, *tokens]
        self.stoi: dict[str, int] = {t: i for i, t in enumerate(self.itos)}

    @classmethod
    def build(cls, texts: Iterable[str], min_count: int = 1) -> Vocabulary:
        """Collect the tokens of ``texts`` that occur at least ``min_count`` times.

        :param texts: training texts
        :param min_count: rarer tokens map to ``UNK``
        """
        counts = Counter(t for text in texts for t in tokenize(text))
        kept = sorted((t for t, c in counts.items() if c >= min_count), key=lambda t: (-counts[t], t))
        return cls(kept)

    def __len__(self) -> int:
        return len(self.itos)

    def __contains__(self, token: str) -> bool:
        return token in self.stoi and self.stoi[token] > self.UNK

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Vocabulary) and self.itos == other.itos

    def __repr__(self) -> str:
        return f"Vocabulary({len(self)} ids)"

    def token_id(self, token: str) -> int:
        """Dense id of a token (``UNK`` when unknown).

        :param token: a token from :func:`tokenize`
        """
        return self.stoi.get(token, self.UNK)

    def encode(self, text: str, max_length: int = MISSION_LENGTH) -> np.ndarray:
        """Encode a text as dense ids.

        :param text: the constraint text; ``ValueError`` (naming it) if it has no words
        :param max_length: output length; longer texts are truncated with a warning
        :return: int64 array of shape ``(max_length,)``, 0-padded
        """
        tokens = _checked_tokens(text)
        return _fit([self.token_id(t) for t in tokens], max_length, text)

    def bucket_lookup_table(self, n_buckets: int = N_BUCKETS) -> np.ndarray:
        """Table from the env's hash-bucket ids (:class:`HashingTokenizer`) to dense ids.

        ``table[hashed_obs]`` turns a mission observation into the ids :meth:`encode` gives,
        except where two known tokens share a bucket: the bucket then maps to the token with the
        smaller dense id (the more frequent one in training), a deterministic choice. Bucket 0
        maps to ``PAD``, buckets of no known token to ``UNK``.

        :param n_buckets: the hashing tokenizer's ``n_buckets``
        :return: int64 array of shape ``(n_buckets,)``
        """
        table = np.full(n_buckets, self.UNK, dtype=np.int64)
        table[0] = self.PAD
        # Walk from the largest dense id down so the smallest one is written last and wins.
        for dense in range(len(self.itos) - 1, self.UNK, -1):
            table[bucket_id(self.itos[dense], n_buckets)] = dense
        return table

    def to_dict(self) -> dict:
        """JSON-safe contents (a list of str), fit for ``torch.save`` / ``torch.load(weights_only=True)``."""
        return {"tokens": self.itos[2:]}

    @classmethod
    def from_dict(cls, data: dict) -> Vocabulary:
        """Rebuild from :meth:`to_dict`; the ids are identical.

        :param data: the dict
        """
        tokens = data["tokens"]
        if not isinstance(tokens, list) or not all(isinstance(t, str) for t in tokens):
            raise ValueError("vocabulary dict must hold 'tokens': a list of str")
        return cls(tokens)
