"""Naive-Bayes rule-based interpreter (POLCO appendix A.2)."""

import json
import math
from fractions import Fraction as F
from pathlib import Path

import numpy as np
import pytest

from sb3_polco.constraints import Constraint, all_keys, parse_key
from sb3_polco.interpreter.rule_based import RuleBasedInterpreter, features
from sb3_polco.text import CrowdTextSource, SyntheticTextSource

DATA_DIR = Path(__file__).resolve().parents[1].parent / "shared" / "hazardworld"
needs_data = pytest.mark.skipif(not DATA_DIR.is_dir(), reason=f"crowd-sourced texts not found at {DATA_DIR}")

# Toy relational corpus. Vocabulary V = {avoid, lava, far, water}, |V| = 4, alpha = 1.
TOY = [("lava0", "Avoid lava."), ("lava1", "lava far"), ("water0", "avoid water")]


def _normalise(scores):
    z = sum(scores.values())
    return {k: float(v / z) for k, v in scores.items()}


def test_toy_corpus_gives_the_hand_computed_posterior():
    model = RuleBasedInterpreter().fit(TOY, kind="relational")
    post = model.log_posteriors("water far, zzz")  # "zzz" was never seen: ignored; "," is not a feature

    # entity: docs lava 2, water 1, grass 0 -> priors (n_c + 1) / (3 + 3)
    # words per class: lava {avoid 1, lava 2, far 1} = 4, water {avoid 1, water 1} = 2, grass 0
    # P(c) * P(water | c) * P(far | c), P(w | c) = (n_wc + 1) / (n_c + 4)
    entity = {
        "grass": F(1, 6) * F(1, 4) * F(1, 4),
        "lava": F(3, 6) * F(1, 8) * F(2, 8),
        "water": F(2, 6) * F(2, 6) * F(1, 6),
    }
    # distance: docs d0 2, d1 1, d2 0, d3 0 -> priors (n_d + 1) / (3 + 4)
    # words: d0 {avoid 2, lava 1, water 1} = 4, d1 {lava 1, far 1} = 2, d2 = d3 = 0
    distance = {
        0: F(3, 7) * F(2, 8) * F(1, 8),
        1: F(2, 7) * F(1, 6) * F(2, 6),
        2: F(1, 7) * F(1, 4) * F(1, 4),
        3: F(1, 7) * F(1, 4) * F(1, 4),
    }
    for got, want in ((post["entity"], _normalise(entity)), (post["distance"], _normalise(distance))):
        assert set(got) == set(want)
        for label, p in want.items():
            assert math.exp(got[label]) == pytest.approx(p, rel=1e-12)
    # water: 1/54 > lava 1/64 > grass 1/96; d1: 4/252 > d0 6/448 > d2 = d3 1/112
    assert model.predict_key("water far, zzz") == "water1"
    assert model.predict_constraint("water far") == Constraint("relational", "water", distance=1)
    assert model.predict_budget("water far") == 0.0


def test_budget_prediction_and_persistence():
    pairs = [("lava3", "lava 3 times"), ("lava0", "never lava"), ("grass3", "grass three times"), ("water0", "never water")]
    model = RuleBasedInterpreter().fit(pairs, kind="budgetary")
    assert model.predict_key("touch grass at most 3 times") == "grass3"
    assert model.predict_budget("never touch lava") == 0.0
    assert model.predict_budget("lava three times") == 3.0
    restored = RuleBasedInterpreter.from_dict(json.loads(json.dumps(model.to_dict())))
    for text in ("water 3 times", "never grass", "something else"):
        assert restored.log_posteriors(text) == model.log_posteriors(text)


def test_sequential_predictions_are_always_valid_keys():
    model = RuleBasedInterpreter().fit(SyntheticTextSource("sequential", "train"))
    source = SyntheticTextSource("sequential", "test")
    rng = np.random.default_rng(0)
    for _ in range(50):
        assert model.predict_key(source.sample_pair(rng)[1]) in all_keys("sequential")
    # A "before" constraint cannot release what it forbids. Here every component's own argmax
    # (entity lava, trigger lava, mode before) would give the invalid "blavalava".
    model = RuleBasedInterpreter().fit(
        [("bwaterlava", "until x"), ("alavalava", "y y"), ("blavagrass", "until y")], "sequential"
    )
    post = model.log_posteriors("until y")
    assert [max(p, key=p.get) for p in post.values()] == ["lava", "lava", "before"]
    key = model.predict_key("until y")
    scores = {
        k: post["entity"][c.entity] + post["trigger"][c.trigger] + post["mode"][c.mode]
        for k, c in ((k, parse_key("sequential", k)) for k in all_keys("sequential"))
    }
    assert key == max(scores, key=scores.get) == "blavagrass"


def test_errors():
    with pytest.raises(RuntimeError, match="not fitted"):
        RuleBasedInterpreter().predict_key("avoid lava")
    with pytest.raises(ValueError, match="kind="):
        RuleBasedInterpreter().fit(TOY)
    with pytest.raises(ValueError, match="unknown relational constraint key 'lava9'"):
        RuleBasedInterpreter().fit([("lava9", "x")], kind="relational")


def test_features_bigrams():
    assert features("Don't touch lava!") == ["do", "not", "touch", "lava"]
    # punctuation is dropped before pairing, so "lava, avoid" gives the bigram "lava avoid"
    assert features("after lava, avoid water", ngrams=2) == [
        "after", "lava", "avoid", "water", "after lava", "lava avoid", "avoid water"
    ]  # fmt: skip


@needs_data
@pytest.mark.parametrize(("kind", "entity_min", "number_min"), [("budgetary", 0.9, 0.85), ("relational", 0.9, 0.9)])
def test_real_split_accuracy_is_far_above_chance(kind, entity_min, number_min):
    # chance: entity 1/3; budget 1/6; distance 1/4 (test keys are about balanced)
    model = RuleBasedInterpreter().fit(CrowdTextSource(kind, "train", DATA_DIR))
    scores = model.evaluate(CrowdTextSource(kind, "test", DATA_DIR))
    number = "budget" if kind == "budgetary" else "distance"
    assert scores["entity"] >= entity_min, scores
    assert scores[number] >= number_min, scores


@needs_data
def test_real_split_sequential_is_above_chance():
    # Bag of words cannot tell "after lava, avoid water" from "after water, avoid lava": entity and
    # trigger stay near chance (1/3, measured 0.43/0.45); the mode words ("before", "until") are learnt.
    model = RuleBasedInterpreter().fit(CrowdTextSource("sequential", "train", DATA_DIR))
    scores = model.evaluate(CrowdTextSource("sequential", "test", DATA_DIR))
    assert scores["mode"] >= 0.8, scores  # majority class: 0.6
    assert scores["entity"] > 1 / 3 and scores["trigger"] > 1 / 3, scores
