"""Entity-permutation augmentation of the Stage-1 texts (sb3_polco.interpreter.augment)."""

import numpy as np
import pytest

from sb3_polco.interpreter.augment import (
    augment_entity_permutations,
    binomial_tail,
    drop_mislabelled,
    entity_lexicon,
    mislabelled_texts,
    permute_text,
    permuted_key,
)
from sb3_polco.interpreter.stage1 import PretrainSettings, pretrain, text_split
from sb3_polco.interpreter.text_source import DictTextSource

TEMPLATES = ("do not touch {e} more than {h} times", "Avoid the {e} {h} times at most", "{e} only {h} times")


def toy_budgetary() -> dict[str, list[str]]:
    texts = {f"{e}{h}": [t.format(e=e, h=h) for t in TEMPLATES] for e in ("lava", "grass", "water") for h in range(3)}
    texts["lava1"] += ["never step in lavva more than 1 times"]  # misspelt: must not be permuted
    texts["lava2"] += ["magma is fine 2 times"]  # a synonym too rare to be significant
    return texts


def test_binomial_tail_against_hand_values():
    assert binomial_tail(3, 3, 0.5) == pytest.approx(0.125)
    assert binomial_tail(2, 3, 0.5) == pytest.approx(0.5)
    assert binomial_tail(0, 4, 0.3) == pytest.approx(1.0)


def test_lexicon_keeps_only_significant_pure_words():
    lexicon = entity_lexicon(toy_budgetary(), "budgetary")
    # "lava": 9 texts, all lava keys, (1/3)^9 ≈ 5e-5; "magma", "lavva": one text each; "times": every key
    assert {e: dict(words) for e, words in lexicon.items()} == {"lava": {"lava": 9}, "grass": {"grass": 9},
                                                                 "water": {"water": 9}}


def test_a_chance_word_in_sequential_texts_is_not_an_entity_word():
    # 4 of the 6 keys involve lava: "already" in three lava texts has tail (2/3)^3 ≈ 0.3
    texts = {"alavagrass": ["after lava already avoid grass"] * 1 + ["after lava avoid grass"] * 4,
             "agrasslava": ["after grass already avoid lava"] + ["after grass avoid lava"] * 4,
             "awaterlava": ["after water already avoid lava"] + ["after water avoid lava"] * 4,
             "alavawater": ["after lava avoid water"] * 5,
             "agrasswater": ["after grass avoid water"] * 5, "awatergrass": ["after water avoid grass"] * 5}
    lexicon = entity_lexicon(texts, "sequential", max_p_value=0.05)
    assert "already" not in lexicon["lava"]
    assert set(lexicon["lava"]) == {"lava"}


def test_permuted_keys():
    rotate = {"lava": "water", "water": "grass", "grass": "lava"}
    assert permuted_key("sequential", "alavagrass", rotate) == "awaterlava"
    assert permuted_key("sequential", "bgrasswater", rotate) == "blavagrass"
    assert permuted_key("budgetary", "lava5", rotate) == "water5"
    assert permuted_key("relational", "grass0", rotate) == "lava0"


def test_permute_text_swaps_entity_words_and_keeps_case():
    lexicon = entity_lexicon(toy_budgetary(), "budgetary")
    swap = {"lava": "grass", "grass": "lava", "water": "water"}
    out = permute_text("Lava first, then grass; water and lavva stay.", swap, lexicon, np.random.default_rng(0))
    assert out == "Grass first, then lava; water and lavva stay."


def test_augmented_source_relabels_and_skips_texts_it_cannot_read():
    source = DictTextSource("budgetary", toy_budgetary(), "train")
    augmented = augment_entity_permutations(source, seed=0)
    assert "do not touch lava more than 1 times" in augmented.texts("lava1")  # originals kept
    assert augmented.texts("water1").count("do not touch water more than 1 times") == 1  # no duplicates
    all_texts = [t for key in augmented.keys for t in augmented.texts(key)]
    assert all_texts.count("never step in lavva more than 1 times") == 1  # not permuted: "lavva" is unknown
    assert all_texts.count("magma is fine 2 times") == 1
    # every permuted text names its new key's hazard
    for key in augmented.keys:
        entity = key.rstrip("0123456789")
        for text in augmented.texts(key):
            if "lavva" not in text and "magma" not in text:
                assert entity in text.lower(), (key, text)
    again = augment_entity_permutations(source, seed=0)
    assert {k: again.texts(k) for k in again.keys} == {k: augmented.texts(k) for k in augmented.keys}


def test_only_hazards_with_known_words_are_permuted():
    texts = {k: v[:1] if k.startswith("water") else v for k, v in toy_budgetary().items()}  # "water": 3 texts
    texts["lava0"].append("lava burns, touch it 0 times")
    augmented = augment_entity_permutations(DictTextSource("budgetary", texts, "train"), seed=0)
    assert augmented.texts("water0") == ["do not touch water more than 0 times"]
    assert "grass burns, touch it 0 times" in augmented.texts("grass0")  # lava and grass swap
    lava_only = {k: v for k, v in toy_budgetary().items() if k.startswith("lava")}
    unchanged = augment_entity_permutations(DictTextSource("budgetary", lava_only, "train"), seed=0)
    assert {k: unchanged.texts(k) for k in unchanged.keys} == lava_only


def test_pretrain_with_entity_permutations_fits_more_texts():
    texts = toy_budgetary()
    texts["lava0"].append("lava burns, touch it 0 times")  # its two images are new texts of grass0 and water0
    source = DictTextSource("budgetary", texts, "train")
    common = dict(kind="budgetary", trajectories=20, rollout_length=10, epochs=1, threads=1, val_fraction=0.0)
    _, plain = pretrain(PretrainSettings(**common), source=source, progress=False, log=lambda *_: None)
    _, permuted = pretrain(PretrainSettings(**common, entity_permutations=True), source=source, progress=False,
                           log=lambda *_: None)
    assert (plain["n_fit_texts"], permuted["n_fit_texts"]) == (30, 32)


@pytest.mark.parametrize("kind, expected", [("budgetary", False), ("relational", True), ("sequential", True)])
def test_entity_permutations_default_per_kind(kind, expected):
    settings = PretrainSettings(kind=kind, trajectories=4, rollout_length=5, epochs=1, threads=1, val_fraction=0.0)
    _, report = pretrain(settings, text_source="synthetic", progress=False, log=None)
    assert report["settings"]["entity_permutations"] is expected
    plain = PretrainSettings(kind=kind, trajectories=4, rollout_length=5, epochs=1, threads=1, val_fraction=0.0,
                             entity_permutations=False)
    _, plain_report = pretrain(plain, text_source="synthetic", progress=False, log=None)
    assert (report["n_fit_texts"] > plain_report["n_fit_texts"]) is expected


def test_a_text_naming_only_another_hazard_is_mislabelled():
    texts = toy_budgetary()
    texts["grass2"].append("never step on water more than 2 times")  # filed under the wrong hazard
    texts["water1"].append("grass is fine, but touch water 1 times at most")  # names its own hazard too: kept
    source = DictTextSource("budgetary", texts, "train")
    assert mislabelled_texts(source) == [("grass2", "never step on water more than 2 times")]
    dropped = drop_mislabelled(source)
    assert dropped.texts("grass2") == toy_budgetary()["grass2"]
    assert {k: dropped.texts(k) for k in dropped.keys if k != "grass2"} == \
        {k: v for k, v in texts.items() if k != "grass2"}  # misspelt, synonym and other texts stay
    only = {**texts, "lava0": ["avoid water 0 times"]}  # a key keeps its text rather than go empty
    assert drop_mislabelled(DictTextSource("budgetary", only, "train")).texts("lava0") == ["avoid water 0 times"]


def test_stage1_drops_mislabelled_fitting_texts_only_when_asked():
    texts = toy_budgetary()
    texts["grass2"].append("never step on water more than 2 times")
    source = DictTextSource("budgetary", texts, "train")
    common = dict(kind="budgetary", trajectories=20, val_fraction=0.0)
    kept, _, _, _ = text_split(PretrainSettings(**common), source)
    dropped, _, _, _ = text_split(PretrainSettings(**common, drop_mislabelled=True), source)
    assert "never step on water more than 2 times" in kept.texts("grass2")
    assert "never step on water more than 2 times" not in dropped.texts("grass2")
    with pytest.raises(ValueError, match="drop_mislabelled must be true or false"):
        PretrainSettings(**common, drop_mislabelled="yes").check()
