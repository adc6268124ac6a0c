"""Crowd-sourced and synthetic constraint-text sources."""

import json
import re
import warnings
from pathlib import Path

import numpy as np
import pytest

from sb3_polco.constraints import ENTITIES, all_keys, parse_key
from sb3_polco.interpreter.text_source import DictTextSource
from sb3_polco.text import (
    CrowdTextSource,
    HashingTokenizer,
    SyntheticTextSource,
    TextDataError,
    make_text_source,
    require_data_dir,
    resolve_data_dir,
    synthetic,
    tokenize,
)

DATA_DIR = Path(__file__).resolve().parents[1].parent / "shared" / "hazardworld"
needs_data = pytest.mark.skipif(not DATA_DIR.is_dir(), reason=f"crowd-sourced texts not found at {DATA_DIR}")
KINDS = ("budgetary", "relational", "sequential", "lavawall")


@pytest.fixture(autouse=True)
def _no_env_data_dir(monkeypatch):
    monkeypatch.delenv("POLCO_DATA_DIR", raising=False)


# --- data folder ------------------------------------------------------------------------------
def test_resolve_data_dir(monkeypatch, tmp_path):
    assert resolve_data_dir() is None
    assert resolve_data_dir(tmp_path) == tmp_path
    monkeypatch.setenv("POLCO_DATA_DIR", str(tmp_path))
    assert resolve_data_dir() == tmp_path
    assert resolve_data_dir("/elsewhere") == Path("/elsewhere")  # the argument wins


def test_require_data_dir_says_how_to_set_it(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"--data-dir.*POLCO_DATA_DIR"):
        require_data_dir()
    with pytest.raises(FileNotFoundError, match="does not exist"):
        require_data_dir(tmp_path / "missing")
    with pytest.raises(FileNotFoundError, match="POLCO_DATA_DIR"):
        CrowdTextSource("budgetary")
    assert require_data_dir(tmp_path) == tmp_path


# --- crowd-sourced files ------------------------------------------------------------------------
@needs_data
@pytest.mark.parametrize(
    ("kind", "n_train", "n_test"), [("budgetary", 344, 88), ("relational", 214, 48), ("sequential", 229, 60)]
)
def test_crowd_counts_match_the_readme(kind, n_train, n_test):
    train, test = CrowdTextSource(kind, "train", DATA_DIR), CrowdTextSource(kind, "test", DATA_DIR)
    assert (len(train), len(test)) == (n_train, n_test)
    assert train.keys == sorted(all_keys(kind)) == test.keys
    assert train.path == DATA_DIR / f"{kind}-train.json"
    assert len(train.pairs()) == n_train


@needs_data
def test_lavawall_uses_the_budgetary_lava_texts():
    lavawall = CrowdTextSource("lavawall", "test", DATA_DIR)
    budgetary = CrowdTextSource("budgetary", "test", DATA_DIR)
    assert lavawall.keys == [f"lava{h}" for h in range(6)]
    assert lavawall.path.name == "budgetary-test.json"
    assert all(lavawall.texts(k) == budgetary.texts(k) for k in lavawall.keys)
    assert parse_key("lavawall", "lava2") == lavawall.constraint("lava2")
    with pytest.raises(ValueError, match="not served"):
        lavawall.texts("water2")


@needs_data
def test_crowd_sampling_is_seeded_and_uniform_over_a_keys_texts():
    source = CrowdTextSource("relational", "train", DATA_DIR, keys=["water2", "lava1"])
    assert source.keys == ["lava1", "water2"]
    a = [source.sample_pair(np.random.default_rng(3)) for _ in range(3)]
    b = [source.sample_pair(np.random.default_rng(3)) for _ in range(3)]
    assert a == b
    rng = np.random.default_rng(0)
    texts = source.texts("lava1")
    drawn = {source.sample("lava1", rng) for _ in range(400)}
    assert drawn == set(texts)
    assert len(source) == len(texts) + len(source.texts("water2"))


def _write(tmp_path, kind, split, data):
    path = tmp_path / f"{kind}-{split}.json"
    path.write_text(data if isinstance(data, str) else json.dumps(data))
    return path


def _valid(kind):
    return {key: [f"text for {key}", f"another text for {key}"] for key in all_keys(kind)}


def test_crowd_loads_a_valid_file(tmp_path):
    _write(tmp_path, "sequential", "test", _valid("sequential"))
    source = CrowdTextSource("sequential", "test", data_dir=tmp_path)
    assert len(source) == 2 * 15
    assert source.texts("bwaterlava") == ["text for bwaterlava", "another text for bwaterlava"]


def test_crowd_missing_file_names_the_path(tmp_path):
    with pytest.raises(FileNotFoundError, match=re.escape(str(tmp_path / "relational-train.json"))):
        CrowdTextSource("relational", data_dir=tmp_path)


def test_crowd_malformed_json_names_file_and_position(tmp_path):
    _write(tmp_path, "budgetary", "train", '{"lava0": ["avoid lava"],\n "lava1": [oops]}')
    with pytest.raises(TextDataError, match=r"budgetary-train\.json.*line 2 column"):
        CrowdTextSource("budgetary", data_dir=tmp_path)


@pytest.mark.parametrize(
    ("mutate", "pattern"),
    [
        (lambda d: d.update(lava9=["x"]), r"unknown budgetary key 'lava9'; expected keys lava0, "),
        (lambda d: d.update(lava2=[]), r"'lava2' must map to a non-empty list"),
        (lambda d: d.update(lava2="avoid lava"), r"'lava2' must map to a non-empty list"),
        (lambda d: d["grass1"].append(3), r"key 'grass1', index 2: expected a non-empty string, got 3"),
        (lambda d: d["grass1"].insert(0, "  "), r"key 'grass1', index 0: expected a non-empty string"),
        (lambda d: [d.pop("water4"), d.pop("lava0")], r"missing budgetary keys lava0, water4"),
    ],
)
def test_crowd_content_errors_name_file_and_problem(tmp_path, mutate, pattern):
    data = _valid("budgetary")
    mutate(data)
    _write(tmp_path, "budgetary", "train", data)
    with pytest.raises(TextDataError, match=r"budgetary-train\.json: .*" + pattern):
        CrowdTextSource("budgetary", data_dir=tmp_path)


def test_crowd_top_level_must_be_an_object(tmp_path):
    _write(tmp_path, "budgetary", "train", ["avoid lava"])
    with pytest.raises(TextDataError, match="expected a JSON object"):
        CrowdTextSource("budgetary", data_dir=tmp_path)


def test_unknown_split_and_keys_are_errors(tmp_path):
    with pytest.raises(ValueError, match="unknown split 'dev'"):
        CrowdTextSource("budgetary", "dev", data_dir=tmp_path)
    with pytest.raises(ValueError, match="unknown split 'dev'"):
        SyntheticTextSource("budgetary", "dev")
    with pytest.raises(ValueError, match="unknown relational constraint key 'lava5'; the relational keys are "
                                         "lava0, lava1, lava2, lava3, grass0"):
        SyntheticTextSource("relational", keys=["lava1", "lava5"])
    with pytest.raises(ValueError) as error:  # the message reaches `polco render --key`: no argument name in it
        SyntheticTextSource("lavawall", keys=["foo9"])
    assert str(error.value) == ("unknown lavawall constraint key 'foo9'; the lavawall keys are lava0, lava1, lava2, "
                                "lava3, lava4, lava5")
    with pytest.raises(ValueError, match="at least one"):
        SyntheticTextSource("relational", keys=[])
    _write(tmp_path, "budgetary", "train", _valid("budgetary"))
    with pytest.raises(ValueError, match="unknown budgetary constraint key 'agrasslava'"):
        CrowdTextSource("budgetary", data_dir=tmp_path, keys=["agrasslava"])


def test_a_lavawall_text_under_no_lava_key_names_the_key():
    # Lavawall drops the non-lava keys of a budgetary file, but a text given only under such a key (`polco render
    # --env HazardWorld-Lavawall-v0 --key grass3 --text ...`) must be named, not reported as an empty key list.
    assert DictTextSource("lavawall", {"lava2": ["a"], "grass3": ["b"]}).keys == ["lava2"]
    with pytest.raises(ValueError) as error:
        DictTextSource("lavawall", {"grass3": ["Avoid grass."]})
    assert str(error.value) == ("no lavawall constraint key among grass3; the lavawall keys are lava0, lava1, lava2, "
                                "lava3, lava4, lava5")


# --- make_text_source ---------------------------------------------------------------------------
def test_make_text_source_picks_crowd_only_with_a_data_dir(monkeypatch, tmp_path):
    _write(tmp_path, "relational", "test", _valid("relational"))
    assert isinstance(make_text_source("relational", "test"), SyntheticTextSource)
    assert isinstance(make_text_source("relational", "test", data_dir=tmp_path), CrowdTextSource)
    assert isinstance(make_text_source("relational", "test", data_dir=tmp_path, source="synthetic"), SyntheticTextSource)
    with pytest.raises(FileNotFoundError, match="POLCO_DATA_DIR"):
        make_text_source("relational", "test", source="crowd")
    monkeypatch.setenv("POLCO_DATA_DIR", str(tmp_path))
    source = make_text_source("relational", "test", keys=["grass0"])
    assert isinstance(source, CrowdTextSource) and source.keys == ["grass0"]
    with pytest.raises(ValueError, match=r"unknown text source 'crowdsourced'; expected one of auto, crowd, synthetic"):
        make_text_source("relational", source="crowdsourced")


# --- synthetic generator ------------------------------------------------------------------------
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("split", ["train", "test"])
def test_synthetic_renders_every_key(kind, split):
    source = SyntheticTextSource(kind, split)
    assert source.keys == sorted(all_keys(kind))
    tokenizer = HashingTokenizer()
    rng = np.random.default_rng(0)
    for key in source.keys:
        truth = parse_key(kind, key)
        texts = source.texts(key) + [source.sample(key, rng) for _ in range(5)]
        assert len(source.texts(key)) >= 5
        for text in texts:
            tokens = tokenize(text)
            assert truth.entity in tokens, (key, text)
            if truth.trigger is not None:
                assert truth.trigger in tokens, (key, text)
            assert "{" not in text and "  " not in text, text
            with warnings.catch_warnings():
                warnings.simplefilter("error")  # no truncation warning either
                tokenizer.encode(text)
    assert len(source) == sum(len(source.texts(k)) for k in source.keys)


@pytest.mark.parametrize("kind", ["budgetary", "relational"])
def test_synthetic_numbers_match_the_key(kind):
    source = SyntheticTextSource(kind, "train")
    rng = np.random.default_rng(1)
    for key in source.keys:
        truth = parse_key(kind, key)
        n = truth.distance if kind == "relational" else truth.budget
        for _ in range(20):
            numbers = {t for t in tokenize(source.sample(key, rng)) if t.isdigit()}
            # the number of the key, or n + 1 in "fewer than n + 1" phrasings; none in "never" phrasings
            assert numbers <= {str(n), str(n + 1)}, (key, numbers)


def test_synthetic_train_and_test_templates_are_disjoint():
    groups = [synthetic.BUDGET_COUNT, synthetic.BUDGET_NEVER, synthetic.RELATIONAL_DISTANCE, synthetic.RELATIONAL_ZERO,
              synthetic.SEQUENTIAL_AFTER, synthetic.SEQUENTIAL_BEFORE]  # fmt: skip
    for group in groups:
        train, test = synthetic.split_templates(group, "train"), synthetic.split_templates(group, "test")
        assert len(group) >= 12 and train and test
        assert not set(train) & set(test)
        assert set(train) | set(test) == set(group)
    for kind in ("budgetary", "relational", "sequential"):
        n_templates = sum(len(g) for p, g in synthetic._groups(parse_key(kind, all_keys(kind)[1])))
        assert n_templates >= 15
        train, test = SyntheticTextSource(kind, "train"), SyntheticTextSource(kind, "test")
        for key in train.keys:
            assert not set(train.texts(key)) & set(test.texts(key))


def test_synthetic_sampling_is_seeded():
    source = SyntheticTextSource("sequential", "train")
    a = [source.sample_pair(np.random.default_rng(7)) for _ in range(2)]
    b = [source.sample_pair(np.random.default_rng(7)) for _ in range(2)]
    assert a[0] == a[1] == b[0]
    rng1, rng2 = np.random.default_rng(11), np.random.default_rng(11)
    assert [source.sample("alavawater", rng1) for _ in range(30)] == [source.sample("alavawater", rng2) for _ in range(30)]
    assert len({source.sample("alavawater", rng1) for _ in range(30)}) > 20  # varied, not one sentence
    assert SyntheticTextSource("sequential", "train").texts("bgrasswater") == source.texts("bgrasswater")


def test_synthetic_numbers_appear_as_digits_and_words():
    source = SyntheticTextSource("budgetary", "train", keys=["water3"])
    rng = np.random.default_rng(0)
    texts = [source.sample("water3", rng) for _ in range(100)]
    assert any(re.search(r"\b3\b", t) for t in texts)
    assert any(re.search(r"\bthree\b", t, re.I) for t in texts)
    ones = [SyntheticTextSource("budgetary", "test").sample("lava1", rng) for _ in range(100)]
    assert any("once" in t for t in ones) and any(re.search(r"\b(1|one) time\b", t) for t in ones)
    assert set(ENTITIES) == set(synthetic.ENTITY_PHRASES)


@needs_data
def test_synthetic_texts_are_not_the_dataset():
    # A few short generic sentences ("Never enter grass.") can coincide; the generator must not be the dataset.
    for kind in ("budgetary", "relational", "sequential"):
        crowd = {
            " ".join(tokenize(t)) for split in ("train", "test") for _, t in CrowdTextSource(kind, split, DATA_DIR).pairs()
        }
        synthetic_texts = [" ".join(tokenize(t)) for _, t in SyntheticTextSource(kind, "train").pairs()]
        assert sum(t in crowd for t in synthetic_texts) <= 0.01 * len(synthetic_texts)
