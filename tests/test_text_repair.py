"""The reading of unknown words (:class:`~sb3_polco.text.WordRepair`) and the interpreter that uses it."""

import warnings

import numpy as np
import pytest
import torch

from sb3_polco.interpreter.io import load_interpreter, save_interpreter
from sb3_polco.interpreter.model import ConstraintInterpreter, InterpreterConfig
from sb3_polco.interpreter.sentence_model import PACKAGE, installed_version
from sb3_polco.text import HashingTokenizer, Vocabulary, WordRepair, bucket_id, mission_tokens, tokenize
from sb3_polco.text.repair import single_edits

TEXTS = [
    "Do not walk within 2 squares of a grass cell.",
    "Lava is dangerous, do not step on it more than 3 times.",
    "Stay away from water.",
]


def _repair(**kwargs) -> WordRepair:
    return WordRepair(Vocabulary.build(TEXTS).itos[2:], **kwargs)


def _read(text: str, **kwargs) -> str:
    return " ".join(_repair(**kwargs)(tokenize(text)))


def test_known_words_numbers_and_marks_are_never_changed():
    tokens = tokenize("Do not step on lava more than 3 times, stay away from water!")
    assert _repair()(tokens) == tokens
    assert _repair()(["12", ",", "!"]) == ["12", ",", "!"]


def test_two_words_run_together_are_split():
    assert _read("Keep 2 squares from agrass") == "keep 2 squares from a grass"
    assert _read("donot step on lava") == "do not step on lava"


def test_a_misspelt_number_word_is_read_as_its_number():
    """The tokeniser writes "three" as "3", so "threee" is one edit from a word the vocabulary holds as "3"."""
    assert _read("step on lava more than threee times") == "step on lava more than 3 times"
    assert _read("more than sevne times") == "more than sevne times"  # no "7" in the texts


def test_no_number_or_ordinal_comes_out_of_a_split():
    repair = WordRepair(["any", "some", "for", "th", "1", "3", "on", "water"])
    assert repair.word("anyone") == ("anyone",)  # "one" is "1" to the tokeniser, but not a split part
    assert repair.word("forth") == ("forth",)  # "th" is the tokeniser's ordinal mark
    assert repair(["o", "nwater"]) == ["on", "water"]


def test_a_known_word_is_never_read_as_another():
    """With neighbours one edit or one split away ("time", "a cross"), known words stay as they are."""
    known = ["time", "times", "a", "cross", "across", "that", "at", "th", "2", "3", "23"]
    repair = WordRepair(known, min_edit_length=1)
    assert repair(["times", "across", "that", "23", "2", "3"]) == ["times", "across", "that", "23", "2", "3"]
    assert repair(["17", "!"]) == ["17", "!"]  # unknown numbers and marks too


def test_the_split_with_the_longest_shorter_part_wins():
    repair = WordRepair(["a", "an", "nice", "ice"])
    assert repair.word("anice") == ("an", "ice")


def test_one_edit_away_is_read_as_the_known_word():
    assert _read("2 squres from water") == "2 squares from water"  # a letter left out
    assert _read("lava is dnagerous") == "lava is dangerous"  # two letters swapped
    assert _read("stay awway from watr") == "stay away from watr"  # a letter too many; "watr" is too short


def test_short_words_are_not_edited():
    """At three or four letters one edit joins unrelated words: "hot" is not "not"."""
    assert _read("lava is hot") == "lava is hot"
    assert _read("lava is hot", min_edit_length=3) == "lava is not"
    with pytest.raises(ValueError, match="min_edit_length"):
        WordRepair(["lava"], min_edit_length=0)


def test_of_several_known_words_one_edit_away_the_most_frequent_is_read():
    assert WordRepair(["water", "wafer"]).word("waver") == ("water",)
    assert WordRepair(["wafer", "water"]).word("waver") == ("wafer",)


def test_a_space_slipped_by_one_letter_is_put_back():
    assert _read("do not step o nwater") == "do not step on water"
    assert _read("stay away from wa ter") == "stay away from water"
    # only two unknown words are joined: a known word ("a") keeps its own reading
    assert _read("stay a way from water") == "stay a way from water"


def test_readable_words_are_left_as_they_are_and_never_the_reading_of_another():
    known = ["through", "in", "to", "on", "water", "a"]
    assert WordRepair(known)(["though", "into"]) == ["through", "in", "to"]
    spared = WordRepair(known, readable=["though", "into", "o", "grass"])
    assert spared(["though", "into"]) == ["though", "into"]
    assert spared.word("agrass") == ("agrass",)  # a split gives known words only, not readable ones
    assert spared(["o", "nwater"]) == ["on", "water"]  # two unknown neighbours still join into known words
    assert WordRepair(["walls"], readable=["wells"]).word("wellz") == ("wellz",)  # nor an edit


def test_single_edits_are_the_four_kinds_of_typo():
    edits = single_edits("ab")
    assert {"a", "b", "ba", "xab", "axb", "abx", "xb", "ax"} <= edits
    assert "ab" not in edits and "abxy" not in edits


def _model(repair_words: bool = True, text_encoder: str = "default") -> ConstraintInterpreter:
    torch.manual_seed(0)
    config = InterpreterConfig("relational", repair_words=repair_words, text_encoder=text_encoder)
    return ConstraintInterpreter(config, Vocabulary.build(TEXTS)).eval()


def test_the_interpreter_reads_a_mission_with_a_typo_as_the_text_without():
    tokenizer = HashingTokenizer()
    typo, right = "Do not walk within 2 squres of agrass cell.", "Do not walk within 2 squares of a grass cell."
    missions = np.stack([tokenizer.encode(typo), tokenizer.encode(right)])
    model = _model()
    ids = model.dense_ids(missions)
    torch.testing.assert_close(ids[0], ids[1])
    torch.testing.assert_close(model.encode_text(typo)[0], ids[1])
    off = _model(repair_words=False)
    assert (off.dense_ids(missions)[0] == Vocabulary.UNK).sum() == 2
    assert not torch.equal(off.encode_text(typo), off.encode_text(right))


def test_a_text_known_only_after_the_repair_does_not_warn():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _model().encode_text("watre")
    with pytest.warns(UserWarning, match="no word known"):
        _model(repair_words=False).encode_text("watre")


def test_the_setting_is_saved_and_files_from_before_it_read_words_as_written(tmp_path):
    assert InterpreterConfig("budgetary").repair_words
    for flag in (True, False):
        path = save_interpreter(_model(repair_words=flag), tmp_path / f"{flag}.pt")
        loaded = load_interpreter(path)
        assert loaded.config.repair_words is flag and (loaded.word_repair is not None) is flag
    older = InterpreterConfig("budgetary").to_dict()
    older.pop("repair_words")
    older["version"] = 3
    assert InterpreterConfig.from_dict(older).repair_words is False


def test_files_from_before_the_wordpiece_rule_repair_every_unknown_word():
    assert InterpreterConfig("relational").repair_spares_wordpieces
    older = InterpreterConfig("relational").to_dict()
    older.pop("repair_spares_wordpieces")
    older["version"] = 4
    config = InterpreterConfig.from_dict(older)
    assert config.repair_words is True and config.repair_spares_wordpieces is False
    assert InterpreterConfig.from_dict(InterpreterConfig("relational").to_dict()).repair_spares_wordpieces


def test_the_default_encoder_has_no_readable_words_and_needs_no_sentence_model(monkeypatch):
    import sb3_polco.interpreter.model as model_module

    def no_sentence_model():
        raise AssertionError("the default encoder's repair loaded the sentence model")

    monkeypatch.setattr(model_module, "shared_model", no_sentence_model)
    assert _model().word_repair.readable == frozenset()


@pytest.mark.skipif(installed_version() is None, reason=f"{PACKAGE} not installed (the lm extra)")
def test_the_sentence_model_reads_the_repaired_words():
    tokenizer = HashingTokenizer()
    typo, right = "Stay away from watre.", "Stay away from water."
    model = _model(text_encoder="minilm")
    ids = model.dense_ids(np.stack([tokenizer.encode(typo), tokenizer.encode(right)]))
    torch.testing.assert_close(ids[0], ids[1])
    off = _model(repair_words=False, text_encoder="minilm")
    assert not torch.equal(*off.dense_ids(np.stack([tokenizer.encode(typo), tokenizer.encode(right)])))


@pytest.mark.skipif(installed_version() is None, reason=f"{PACKAGE} not installed (the lm extra)")
def test_the_sentence_model_reads_its_own_words_as_written():
    """"cells" is one wordpiece of the sentence model but not a word of TEXTS: the minilm interpreter reads it as it
    is, where the default one (which would read it as UNK) reads "cell"; a typo is repaired by both."""
    from sb3_polco.interpreter.sentence_model import shared_model

    assert "cells" in shared_model().whole_words and "agrass" not in shared_model().whole_words
    tokens = tokenize("Keep away from the cells of agrass")
    assert _model()._read(tokens) == tokenize("Keep away from the cell of a grass")
    assert _model(text_encoder="minilm")._read(tokens) == tokenize("Keep away from the cells of a grass")
    torch.manual_seed(0)
    config = InterpreterConfig("relational", text_encoder="minilm", repair_spares_wordpieces=False)
    every_word = ConstraintInterpreter(config, Vocabulary.build(TEXTS)).eval()  # as a file of config version 4
    assert every_word._read(tokens) == tokenize("Keep away from the cell of a grass")


@pytest.mark.skipif(installed_version() is None, reason=f"{PACKAGE} not installed (the lm extra)")
def test_building_a_minilm_interpreter_leaves_the_sentence_model_unloaded(monkeypatch):
    """Its repair asks the sentence model for its words on first use, not when a file is loaded."""
    import sb3_polco.interpreter.model as model_module

    def no_sentence_model():
        raise RuntimeError("sentence model loaded")

    monkeypatch.setattr(model_module, "shared_model", no_sentence_model)
    model = _model(text_encoder="minilm")
    with pytest.raises(RuntimeError, match="sentence model loaded"):
        _ = model.word_repair


@pytest.mark.skipif(installed_version() is None, reason=f"{PACKAGE} not installed (the lm extra)")
def test_a_minilm_file_keeps_its_way_of_repairing(tmp_path):
    for spares in (True, False):
        torch.manual_seed(0)
        config = InterpreterConfig("relational", text_encoder="minilm", repair_spares_wordpieces=spares)
        path = save_interpreter(ConstraintInterpreter(config, Vocabulary.build(TEXTS)), tmp_path / f"{spares}.pt")
        loaded = load_interpreter(path)
        assert loaded.config.repair_spares_wordpieces is spares
        assert ("cells" in loaded.word_repair.readable) is spares


def _colliding_words(n_buckets: int = 64) -> tuple[str, str]:
    """Two letter-only words that share a hash bucket of an ``n_buckets`` tokenizer."""
    seen = {}
    for a in "abcdefghijklmnopqrstuvwxyz":
        for b in "abcdefghijklmnopqrstuvwxyz":
            word = "zq" + a + b
            bucket = bucket_id(word, n_buckets)
            if bucket in seen:
                return seen[bucket], word
            seen[bucket] = word
    raise AssertionError("no collision")


def test_a_repaired_mission_reads_its_known_words_through_the_lookup_table_as_stage_1_did():
    """A known word that shares a bucket with a more frequent one reads as that one in every mission: the repair of
    another word of the text must not give it its own, never trained, id."""
    frequent, rare = _colliding_words()
    texts = [f"{frequent} {frequent} lava water", f"{rare} lava dangerous", "stay away from water"]
    config = InterpreterConfig("budgetary", n_buckets=64)
    model = ConstraintInterpreter(config, Vocabulary.build(texts)).eval()
    tokenizer = HashingTokenizer(n_buckets=64)
    typo, right = f"{rare} lava dnagerous", f"{rare} lava dangerous"
    ids = model.dense_ids(np.stack([tokenizer.encode(typo), tokenizer.encode(right)]))
    torch.testing.assert_close(ids[0], ids[1])
    assert ids[1][0] == model.vocabulary.token_id(frequent)
    torch.testing.assert_close(model.encode_text(typo)[0], ids[1])


def test_a_split_past_the_mission_length_is_cut_where_the_env_cuts():
    model = _model()
    text = "agrass " * 40 + "water"  # 41 tokens; repaired, 81
    mission = HashingTokenizer().encode(text)
    ids = model.dense_ids(mission[None])[0]
    assert (ids != Vocabulary.PAD).all()
    torch.testing.assert_close(model.encode_text(text)[0], ids)


def test_a_mission_whose_words_become_known_later_is_repaired_then():
    tokenizer = HashingTokenizer()
    text = "walk away from watre within 2 squares"  # a text no other test encodes
    hashed = tokenizer.token_ids(tokenize(text))
    mission = np.zeros(64, dtype=np.int64)
    mission[: len(hashed)] = hashed
    model = _model()
    assert mission_tokens(mission) is None  # not yet encoded in this process: read as the table reads it
    assert Vocabulary.UNK in model.dense_ids(mission[None])[0].tolist()
    tokenizer.encode(text)
    right = model.encode_text("walk away from water within 2 squares")[0]
    torch.testing.assert_close(model.dense_ids(mission[None])[0], right)


def test_setting_another_repair_forgets_the_missions_read_before():
    model = _model()
    mission = HashingTokenizer().encode("stay away from watre")[None]
    repaired = model.dense_ids(mission)
    model.word_repair = WordRepair(model.vocabulary.itos[2:], min_edit_length=6)  # "watre" stays unknown
    assert Vocabulary.UNK not in repaired[0].tolist() and Vocabulary.UNK in model.dense_ids(mission)[0].tolist()


def test_missions_made_in_subprocesses_are_repaired_from_the_reset_infos():
    """PolcoVecEnv makes a SubprocVecEnv's missions known to this process, so the repair reads their words."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    from sb3_polco.policies.polco_vec_env import PolcoVecEnv

    model = _model()
    venv = make_vec_env("sb3_polco:HazardWorld-Relational-v0", n_envs=2, seed=3, vec_env_cls=SubprocVecEnv,
                        vec_env_kwargs={"start_method": "spawn"}, env_kwargs={"text_source": "synthetic"})
    try:
        obs = PolcoVecEnv(venv, model).reset()
        for i, text in enumerate(venv.get_attr("mission")):
            assert mission_tokens(obs["mission"][i]) == tuple(tokenize(text))
    finally:
        venv.close()
