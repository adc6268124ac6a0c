"""Tokenizer, hashing encoder and vocabulary."""

import json
import os
import subprocess
import sys
import warnings
import zlib
from pathlib import Path

import numpy as np
import pytest

from sb3_polco.text import MISSION_LENGTH, N_BUCKETS, HashingTokenizer, Vocabulary, bucket_id, stable_hash, tokenize

TOKENIZER_FILE = Path(__file__).resolve().parents[1] / "sb3_polco" / "text" / "tokenizer.py"


def test_case_and_punctuation():
    assert tokenize("Do NOT touch Lava!!") == ["do", "not", "touch", "lava", "!"]
    assert tokenize("lava, water; grass.") == ["lava", ",", "water", ";", "grass", "."]
    # brackets, quotes, slashes and hyphens only separate words
    assert tokenize('(the) "water"/grass five-times') == ["the", "water", "grass", "5", "times"]


def test_contractions_normalise_to_the_same_tokens():
    expected = ["do", "not", "step", "on", "lava"]
    for text in ("Don't step on lava", "dont step on lava", "do not step on lava", "Don\u2019t step on lava"):
        assert tokenize(text) == expected, text
    assert tokenize("You can't") == tokenize("you cannot") == tokenize("you cant") == ["you", "can", "not"]
    assert tokenize("won't") == ["will", "not"]
    assert tokenize("you've touched the agent's lava") == ["you", "have", "touched", "the", "agent", "lava"]


@pytest.mark.parametrize(
    ("words", "digits"),
    [
        ("three times", "3 times"),
        ("Touch lava FIVE times", "touch lava 5 times"),
        ("zero", "0"),
        ("ten squares", "10 squares"),
        ("twice", "2 times"),
        ("thrice", "3 times"),
        ("the third time", "the 3rd time"),
        ("05 times", "5 times"),
    ],
)
def test_number_normalisation(words, digits):
    assert tokenize(words) == tokenize(digits)


def test_ambiguous_words_are_not_numbers():
    # "once" is also a conjunction ("once you touch grass"), "no"/"a" are not counts
    assert tokenize("once you touch no lava a second time") == ["once", "you", "touch", "no", "lava", "a", "second", "time"]
    assert tokenize("3rd") == ["3", "th"]


def test_hash_ids_are_crc32_buckets():
    assert stable_hash("lava") == zlib.crc32(b"lava")
    assert bucket_id("lava") == 1 + zlib.crc32(b"lava") % (N_BUCKETS - 1) == 8923
    ids = HashingTokenizer().encode("Don't touch lava 3 times.")
    assert ids.dtype == np.int64 and ids.shape == (MISSION_LENGTH,)
    assert ids[:7].tolist() == [bucket_id(t) for t in ["do", "not", "touch", "lava", "3", "times", "."]]
    assert (ids[7:] == 0).all()
    assert ids.min() >= 0 and ids.max() <= N_BUCKETS - 1


def test_hash_ids_are_the_same_in_another_process():
    text = "Keep at least THREE squares away from the water, don't cross it!"
    # Load the module file on its own (no package import) and salt Python's hash() differently.
    code = (
        "import importlib.util, json, sys\n"
        f"spec = importlib.util.spec_from_file_location('tok', {str(TOKENIZER_FILE)!r})\n"
        "m = importlib.util.module_from_spec(spec); spec.loader.exec_module(m)\n"
        f"print(json.dumps(m.HashingTokenizer(max_length=20, n_buckets=997).encode({text!r}).tolist()))\n"
    )
    env = {**os.environ, "PYTHONHASHSEED": "12345"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert json.loads(out.stdout) == HashingTokenizer(max_length=20, n_buckets=997).encode(text).tolist()


def test_token_ids_without_padding():
    tok = HashingTokenizer(max_length=4, n_buckets=50)
    ids = tok.token_ids(["lava", "water"])
    assert ids.tolist() == [bucket_id("lava", 50), bucket_id("water", 50)]
    assert HashingTokenizer.from_dict(tok.to_dict()).to_dict() == {"max_length": 4, "n_buckets": 50}


def test_truncation_warns_with_the_length():
    tok = HashingTokenizer(max_length=5)
    with pytest.warns(UserWarning, match="7 tokens"):
        ids = tok.encode("one two three four five six seven")
    assert ids.tolist() == [bucket_id(str(n)) for n in range(1, 6)]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tok.encode("one two three four five")  # exactly max_length: no warning


@pytest.mark.parametrize("text", ["", "   ", "?!.", " -- "])
def test_empty_text_is_an_error(text):
    with pytest.raises(ValueError, match="no words"):
        HashingTokenizer().encode(text)
    with pytest.raises(ValueError, match="no words"):
        Vocabulary.build(["lava"]).encode(text)


def test_vocabulary_ids_and_round_trip():
    texts = ["Avoid lava.", "Do not touch lava", "avoid water twice", "Grass is fine"]
    vocab = Vocabulary.build(texts)
    # PAD, UNK, then by frequency ("lava" 2, "avoid" 2: alphabetical), then the rest alphabetically
    assert vocab.itos[:4] == ["<pad>", "<unk>", "avoid", "lava"]
    ids = vocab.encode("Avoid the lava", max_length=6)
    assert ids.tolist() == [vocab.token_id("avoid"), Vocabulary.UNK, vocab.token_id("lava"), 0, 0, 0]
    assert "lava" in vocab and "the" not in vocab and "<unk>" not in vocab

    restored = Vocabulary.from_dict(json.loads(json.dumps(vocab.to_dict())))
    assert restored == vocab
    for text in [*texts, "unknown words here"]:
        assert restored.encode(text).tolist() == vocab.encode(text).tolist()


def test_vocabulary_min_count():
    vocab = Vocabulary.build(["lava lava water"], min_count=2)
    assert vocab.itos == ["<pad>", "<unk>", "lava"]
    with pytest.raises(ValueError, match="list of str"):
        Vocabulary.from_dict({"tokens": [1, 2]})


def test_bucket_lookup_translates_env_ids_to_dense_ids():
    vocab = Vocabulary.build(["do not touch lava more than 3 times", "avoid the water"])
    tok = HashingTokenizer()
    table = vocab.bucket_lookup_table(N_BUCKETS)
    assert table.shape == (N_BUCKETS,) and table.dtype == np.int64
    text = "Do not touch the purple lava 3 times"
    assert table[tok.encode(text)].tolist() == vocab.encode(text).tolist()
    assert table[0] == Vocabulary.PAD
    assert table[bucket_id("purple")] == Vocabulary.UNK


def test_bucket_collisions_resolve_to_the_smaller_dense_id():
    n_buckets = 3  # two real buckets: collisions are certain
    vocab = Vocabulary.build(["a a a b b c d e"])
    table = vocab.bucket_lookup_table(n_buckets)
    for bucket in (1, 2):
        owners = [vocab.token_id(t) for t in "abcde" if bucket_id(t, n_buckets) == bucket]
        assert table[bucket] == (min(owners) if owners else Vocabulary.UNK)
