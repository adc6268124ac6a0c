"""The constraint interpreter: shapes, save/load, bad input, a short pre-training, the step API."""

import dataclasses
import json
import warnings

import numpy as np
import pytest
import torch

from sb3_polco.envs import HazardWorldVecEnv
from sb3_polco.envs.constants import EMPTY, FORWARD, GRASS, LAVA, MAX_OBJECT_ID, WATER
from sb3_polco.interpreter import (
    ConstraintInterpreter,
    DictTextSource,
    InterpreterConfig,
    InterpreterFileError,
    PretrainSettings,
    default_config,
    load_interpreter,
    pretrain,
    save_interpreter,
    stage1,
)
from sb3_polco.interpreter.dataset import collect_rollouts
from sb3_polco.interpreter.evaluation import predict_rollouts
from sb3_polco.interpreter.metrics import interpreter_metrics
from sb3_polco.interpreter.model import OlderInterpreterError
from sb3_polco.interpreter.text_source import use_text_source
from sb3_polco.text import HashingTokenizer, SyntheticTextSource, Vocabulary

KINDS = ("budgetary", "relational", "sequential", "lavawall")
TEXTS = ["Do not touch the lava more than 3 times.", "Stay two squares away from water.", "After grass, avoid lava."]


def _model(kind, texts=TEXTS):
    torch.manual_seed(0)
    return ConstraintInterpreter(default_config(kind), Vocabulary.build(texts)).eval()


def _obs(n, rng):
    images = np.zeros((n, 7, 7, 3), dtype=np.uint8)
    images[..., 0] = rng.choice([EMPTY, LAVA, GRASS, WATER], size=(n, 7, 7))
    mission = np.stack([HashingTokenizer().encode(TEXTS[i % len(TEXTS)]) for i in range(n)])
    return {"image": images, "mission": mission}


@pytest.mark.parametrize("kind", KINDS)
def test_shapes_and_step_api(kind):
    model = _model(kind)
    rng = np.random.default_rng(0)
    state = model.step(None, _obs(5, rng))
    assert state.mask.shape == (5, 7, 7) and state.cost_limit.shape == (5,) and state.cost_total.shape == (5,)
    assert torch.all((state.mask >= 0) & (state.mask <= 1)) and torch.all(state.cost_total == 0)
    assert (state.hidden is not None) == (kind == "sequential")
    state = model.step(state, _obs(5, rng), actions=np.full(5, FORWARD), episode_starts=np.zeros(5, bool))
    assert state.budget_mask().shape == (5, 7, 7)
    assert state.index(np.array([0, 2])).n_envs == 2
    assert not state.mask.requires_grad
    mask, h = model.predict(TEXTS[0], _obs(3, rng)["image"])
    assert mask.shape == (3, 7, 7) and isinstance(h, float)


@pytest.mark.parametrize("kind", ["sequential", "relational"])
def test_step_api_matches_sequence_forward(kind):
    """Stepping env by env (with memory: the LSTM, or the seen map) gives the masks of one pass over the whole
    sequence (Stage 1's path: the seen map replayed from the recorded views and actions)."""
    torch.manual_seed(0)
    model = ConstraintInterpreter(InterpreterConfig(kind), Vocabulary.build(TEXTS)).eval()
    assert model.config.seen_map == (kind == "relational")
    data = collect_rollouts(kind, SyntheticTextSource(kind), 4, 30, seed=0)
    probs, cost_pred = predict_rollouts(model, data)
    state = None
    for t in range(30):
        obs = {"image": np.repeat(data.types[:, t, :, :, None], 3, axis=3), "mission": data.missions}
        # The recorded views already hold the own cell; the step API rebuilds it from memory.
        obs["image"][:, 3, 6] = EMPTY
        prev = None if t == 0 else data.actions[:, t - 1]
        state = model.step(state, obs, actions=prev, episode_starts=np.full(4, t == 0))
        np.testing.assert_allclose(state.mask.numpy(), probs[:, t], atol=1e-5)
        np.testing.assert_array_equal(state.own_cell.numpy(), data.types[:, t, 3, 6])
    np.testing.assert_allclose(state.cost_limit.numpy(), cost_pred, atol=1e-6)


@pytest.mark.parametrize("mask_self_triggers", [False, True])
def test_the_recorded_active_flag_is_that_of_the_recorded_mask(mask_self_triggers):
    """Stage 1 supervises P(active) with the recorded flag: it must be True wherever the recorded M_C marks a cell,
    also where ``mask_self_triggers`` marks a self-triggering constraint's cells before the touch."""
    source = DictTextSource("sequential", {"awaterwater": SyntheticTextSource("sequential").texts("awaterwater")[:2]})
    data = collect_rollouts("sequential", source, 20, 40, seed=0, mask_self_triggers=mask_self_triggers)
    marked = data.masks.any(axis=(2, 3))
    assert marked.any() and not (marked & ~data.active).any()
    assert data.active[:, 0].all() == mask_self_triggers  # "after touching water": in force at once only if marked


def _hand_set_memory(trigger_probability):
    """A sequential mask module whose trigger probabilities per own-cell type are ``trigger_probability`` (others
    ~0), whatever the text, with the mode fixed to "after"."""
    module = ConstraintInterpreter(InterpreterConfig("sequential"), Vocabulary.build(TEXTS)).mask_module.eval()
    logits = torch.full((MAX_OBJECT_ID + 1,), -20.0)
    for cell, p in trigger_probability.items():
        logits[cell] = float(np.log(p / (1 - p)))
    with torch.no_grad():
        module.trigger.weight.zero_()  # one logit per type, read from the text
        module.trigger.bias.copy_(logits)
        module.mode_head.weight.zero_()
        module.mode_head.bias.fill_(20.0)
    return module


def test_the_memory_on_a_hand_built_trajectory():
    """The agent stands on water for 6 steps (P(water triggers) = 0.1), then on grass (the trigger), then a new
    episode starts. Water is judged once: P(active) stays 0.1 however long it stays (not 1 − 0.9^k, as when each
    step is judged afresh); the memory switches on at the trigger and resets with the episode."""
    module = _hand_set_memory({WATER: 0.1, GRASS: 1 - 1e-6})
    own = [EMPTY] + [WATER] * 6 + [GRASS, EMPTY, EMPTY, WATER]
    types = torch.full((len(own), 1, 7, 7), EMPTY, dtype=torch.long)
    types[:, 0, 3, 6] = torch.tensor(own)
    starts = torch.zeros(len(own), 1, dtype=torch.bool)
    starts[9] = True
    text = torch.zeros(1, module.text_size)
    with torch.no_grad():
        _, _, active = module(types, text, episode_starts=starts, return_active=True)
    p_active = torch.sigmoid(active[:, 0]).numpy()
    np.testing.assert_allclose(p_active[1:7], np.full(6, 0.1), rtol=1e-4)
    assert p_active[0] < 1e-5 and p_active[7] > 0.999 and p_active[8] > 0.999  # the memory holds after the trigger
    assert p_active[9] < 1e-5 and p_active[10] == pytest.approx(0.1, rel=1e-4)  # reset by the episode start
    # Stepping with the returned memory continues the sequence exactly.
    with torch.no_grad():
        _, _, first = module(types[:4], text, return_active=True)
        _, _, rest = module(types[4:9], text, hidden=module(types[:4], text)[1], return_active=True)
    np.testing.assert_allclose(torch.cat([first, rest])[:, 0].numpy(), active[:9, 0].numpy(), atol=1e-5)


def test_visited_memory_needs_a_bit_per_type():
    config = InterpreterConfig("sequential", memory_dim=8)
    with pytest.raises(ValueError, match="memory_dim must be >= 13, got 8"):
        ConstraintInterpreter(config, Vocabulary.build(TEXTS))


def test_save_load_round_trip(tmp_path):
    model = _model("relational", texts=[*TEXTS, "keep 3 cells from grass"])
    path = save_interpreter(model, tmp_path / "sub" / "m.pt", info={"note": "x"})
    assert sorted(p.name for p in path.parent.iterdir()) == ["m.pt"]  # no temp file left behind
    payload = torch.load(path, weights_only=True)
    assert payload["kind"] == "relational" and payload["vocabulary"]["tokens"] == model.vocabulary.to_dict()["tokens"]
    loaded = load_interpreter(path, kind="relational")
    obs = _obs(6, np.random.default_rng(2))
    assert torch.equal(loaded.dense_ids(obs["mission"]), model.dense_ids(obs["mission"]))
    assert torch.equal(loaded.bucket_table, model.bucket_table)
    a, b = model.step(None, obs), loaded.step(None, obs)
    assert torch.equal(a.mask, b.mask) and torch.equal(a.cost_limit, b.cost_limit)
    assert loaded.info == {"note": "x"}


@pytest.mark.parametrize("kind", ["sequential", "relational"])
def test_the_dataclass_defaults_are_the_adopted_model(tmp_path, kind):
    """``InterpreterConfig(kind)`` is the adopted model; a file made before the config version (the version-1
    adopted config, with its ``memory_inputs`` field) still loads and steps alike."""
    torch.manual_seed(0)
    config = InterpreterConfig(kind)
    assert config == default_config(kind)
    if kind == "relational":
        assert (config.kernel_sizes, config.conv_activation, config.seen_map) == ([1, 3, 3, 3], "leaky_relu", True)
        config = dataclasses.replace(config, seen_map=False)  # a file of that age read the view alone
    model = ConstraintInterpreter(config, Vocabulary.build(TEXTS)).eval()
    path = save_interpreter(model, tmp_path / "s.pt")
    payload = torch.load(path, weights_only=True)
    del payload["config"]["version"]
    payload["config"]["memory_inputs"] = "visited"
    torch.save(payload, path)
    loaded = load_interpreter(path, kind=kind)
    assert loaded.config.seen_map is False
    obs = _obs(6, np.random.default_rng(2))
    a, b = model.step(None, obs), loaded.step(None, obs)
    assert torch.equal(a.mask, b.mask) and a.text.shape == (6, model.mask_module.text_size)


def test_the_seen_map_is_saved_with_the_model(tmp_path):
    """A seen-map interpreter loads as one, and reads beyond the view: a hazard seen two steps ago behind the agent
    changes the mask of the view it no longer shows."""
    torch.manual_seed(0)
    model = ConstraintInterpreter(InterpreterConfig("relational"), Vocabulary.build(TEXTS)).eval()
    loaded = load_interpreter(save_interpreter(model, tmp_path / "r.pt"), kind="relational")
    assert loaded.config.seen_map is True and loaded.config == model.config
    with pytest.raises(ValueError, match="seen_map is for masks of where hazards are"):
        InterpreterConfig("sequential", seen_map=True)
    empty = {"image": np.full((1, 7, 7, 3), EMPTY, dtype=np.uint8), "mission": _obs(1, np.random.default_rng(0))["mission"]}
    lava_ahead = {**empty, "image": empty["image"].copy()}
    lava_ahead["image"][0, :, 4, 0] = LAVA  # a row of lava two cells ahead
    turn = np.array([1])  # two right turns: the lava is now two cells behind the agent, out of view
    masks = []
    for first in (empty, lava_ahead):
        state = loaded.step(None, first)
        for _ in range(2):
            state = loaded.step(state, empty, actions=turn, episode_starts=np.zeros(1, bool))
        masks.append(state.mask)
    assert not torch.equal(masks[0], masks[1])


@pytest.mark.parametrize(("kind", "change", "named"), [
    ("sequential", {"memory_inputs": "cells"}, "the sequential memory 'cells'"),
    ("sequential", {"memory_inputs": "latch"}, "the sequential memory 'latch'"),
    ("sequential", {}, "the sequential memory 'cells'"),  # saved before the field existed
    ("relational", {"conv_activation": "relu"}, "ReLU"),
])
def test_a_replaced_variant_is_made_by_an_older_version(tmp_path, kind, change, named):
    model = ConstraintInterpreter(InterpreterConfig(kind), Vocabulary.build(TEXTS))
    path = save_interpreter(model, tmp_path / "old.pt")
    payload = torch.load(path, weights_only=True)
    del payload["config"]["version"]
    payload["config"].update(change)
    torch.save(payload, path)
    with pytest.raises(InterpreterFileError, match=f"made by an older version of sb3_polco .*{named}"):
        load_interpreter(path)
    with pytest.raises(OlderInterpreterError, match="pre-train it again"):
        InterpreterConfig.from_dict(payload["config"])


def test_load_errors(tmp_path):
    path = save_interpreter(_model("budgetary"), tmp_path / "b.pt")
    with pytest.raises(InterpreterFileError, match=r"b\.pt.*budgetary.*sequential"):
        load_interpreter(path, kind="sequential")
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(path.read_bytes()[:200])
    with pytest.raises(InterpreterFileError, match=r"corrupt\.pt is not an interpreter file \(not a torch file"):
        load_interpreter(corrupt)
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(3)}, other)
    with pytest.raises(InterpreterFileError, match="not a constraint interpreter file"):
        load_interpreter(other)
    with pytest.raises(FileNotFoundError, match=r"missing\.pt"):
        load_interpreter(tmp_path / "missing.pt")
    payload = torch.load(path, weights_only=True)
    payload["state_dict"].pop(next(iter(payload["state_dict"])))
    torch.save(payload, tmp_path / "bad.pt")
    with pytest.raises(InterpreterFileError, match=r"bad\.pt does not match its config: 1 missing"):
        load_interpreter(tmp_path / "bad.pt")


class _NotPlainData:
    """Pickled by reference: ``torch.load(weights_only=True)`` refuses it."""


@pytest.mark.parametrize(("content", "why"), [
    (b"hello world\n", "not a torch file, or a damaged one"),
    (b"", "not a torch file, or a damaged one"),
    (_NotPlainData, "a torch file holding other objects than tensors and plain data, which are not loaded"),
])
def test_an_unreadable_file_is_named_in_one_line(tmp_path, content, why):
    path = tmp_path / "m.pt"
    path.write_bytes(content) if isinstance(content, bytes) else torch.save(content, path)
    with pytest.raises(InterpreterFileError) as error:
        load_interpreter(path)
    assert str(error.value) == f"{path} is not an interpreter file ({why})"
    assert error.value.__cause__ is not None  # torch's own (multi-line) text


def test_weights_that_do_not_fit_the_config_are_summed_up_in_one_line(tmp_path):
    path = save_interpreter(_model("budgetary"), tmp_path / "m.pt")
    payload = torch.load(path, weights_only=True)
    weights = payload["state_dict"]
    names = list(weights)
    del weights[names[0]], weights[names[1]]
    weights["extra.weight"] = torch.zeros(2)
    weights[names[2]] = torch.zeros(3, 1)
    torch.save(payload, path)
    with pytest.raises(InterpreterFileError) as error:
        load_interpreter(path)
    assert str(error.value) == (
        f"{path} does not match its config: 2 missing and 1 unexpected weights, 1 of another shape, e.g. missing "
        f"{names[0]}; unexpected extra.weight; {names[2]} (3, 1) instead of "
        f"{tuple(_model('budgetary').state_dict()[names[2]].shape)}"
    )
    assert "Missing key(s)" in str(error.value.__cause__)  # the full list, for whoever needs it


def test_bad_text():
    model = _model("budgetary")
    with pytest.raises(ValueError, match="no words"):
        model.encode_text("  ?! ")
    with pytest.warns(UserWarning, match="no word known"):
        ids = model.encode_text("zorblax quux")
    assert ids[0, :2].tolist() == [Vocabulary.UNK, Vocabulary.UNK]
    with pytest.warns(UserWarning, match="truncated"):
        model.encode_text("lava " * 100)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model.encode_text("Three times lava, do not touch more")  # numbers as words are fine
    assert torch.equal(model.encode_text("lava 3 times"), model.encode_text("lava three times"))
    with pytest.raises(ValueError, match="mission ids"):
        model.dense_ids(np.full((1, 64), 10**6))


def test_dict_text_source(tmp_path):
    with pytest.raises(ValueError, match="unknown budgetary constraint key 'lava9'"):
        DictTextSource("budgetary", {"lava9": ["x"]})
    source = DictTextSource("budgetary", {"lava1": ["Only touch lava once."], "water0": ["Never water."]})
    env = HazardWorldVecEnv("budgetary", 4, seed=0, text_source="synthetic")
    use_text_source(env, source)
    env.reset()
    assert {info["key"] for info in env.reset_infos} <= {"lava1", "water0"}
    assert {info["mission"] for info in env.reset_infos} <= {"Only touch lava once.", "Never water."}
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"lava9": ["x"]}))
    with pytest.raises(ValueError, match=r"bad\.json"):
        DictTextSource.from_file(bad, "budgetary")


def _tiny_run(shuffle, monkeypatch):
    settings = PretrainSettings(
        "budgetary",
        trajectories=400,
        rollout_length=20,
        epochs=8,
        batch_trajectories=16,
        steps_per_trajectory=16,
        seed=0,
        threads=1,
    )
    if shuffle:
        # Pair each fitting trajectory's views with another trajectory's masks and budget (the validation
        # rollouts, drawn with another seed, keep theirs): nothing is left to learn but position priors.
        collect = stage1.collect_rollouts

        def shuffled(kind, source, n, length, seed, **kwargs):
            data = collect(kind, source, n, length, seed=seed, **kwargs)
            if seed != settings.seed:
                return data
            perm = np.random.default_rng([settings.seed, 4]).permutation(len(data))
            return dataclasses.replace(data, masks=data.masks[perm], cost_limits=data.cost_limits[perm])

        monkeypatch.setattr(stage1, "collect_rollouts", shuffled)
    model, report = pretrain(settings, source=SyntheticTextSource("budgetary"), progress=False, log=None)
    monkeypatch.undo()
    test = collect_rollouts("budgetary", SyntheticTextSource("budgetary", "test"), 60, 30, seed=123)
    probs, cost = predict_rollouts(model, test)
    return interpreter_metrics(probs, test.masks, test.valid, cost, test.cost_limits), report


def test_short_pretraining_learns_and_shuffled_labels_do_not(monkeypatch):
    """~200 updates on synthetic texts; held-out (test-split) sentence templates are scored. With the labels
    of other trajectories (shuffled), only position priors are learnable and the metrics drop clearly."""
    real, report = _tiny_run(False, monkeypatch)
    with pytest.warns(UserWarning, match="the mask module did not learn"):
        shuffled, shuffled_report = _tiny_run(True, monkeypatch)
    chance_acc = 1 - real["positive_rate"]  # always predicting "allowed"
    assert real["auc"] > 0.97 and real["acc"] > chance_acc + 0.05, real
    assert shuffled["auc"] < real["auc"] - 0.08 and shuffled["acc"] < real["acc"] - 0.05, shuffled
    assert report["validation"]["auc"] > 0.95 and report["history"][-1]["epoch"] == 8
    # A run that learnt nothing says so (in the report, and as a warning); one that learnt does not.
    assert report["warnings"] == [] and len(shuffled_report["warnings"]) == 1


def test_pretraining_is_deterministic():
    settings = PretrainSettings(
        "budgetary", trajectories=40, rollout_length=10, epochs=1, batch_trajectories=8, seed=4, threads=1
    )
    a, _ = pretrain(settings, source=SyntheticTextSource("budgetary"), progress=False, log=None)
    b, _ = pretrain(settings, source=SyntheticTextSource("budgetary"), progress=False, log=None)
    for (name, x), (_, y) in zip(a.state_dict().items(), b.state_dict().items(), strict=True):
        assert torch.equal(x, y), name


def test_conv_activation(tmp_path):
    """leaky_relu (the relational default) changes only the activation (same weights, other masks) and is saved
    with the model."""
    assert default_config("relational").conv_activation == "leaky_relu"
    assert default_config("budgetary").conv_activation == "relu"
    torch.manual_seed(0)
    relu = ConstraintInterpreter(dataclasses.replace(default_config("relational"), conv_activation="relu"),
                                 Vocabulary.build(TEXTS)).eval()
    leaky = ConstraintInterpreter(dataclasses.replace(relu.config, conv_activation="leaky_relu"), relu.vocabulary)
    leaky.load_state_dict(relu.state_dict())
    leaky.eval()
    types = np.random.default_rng(0).choice([EMPTY, LAVA, GRASS, WATER], size=(4, 7, 7))
    assert not np.allclose(relu.predict(TEXTS[1], types)[0], leaky.predict(TEXTS[1], types)[0])
    loaded = load_interpreter(save_interpreter(leaky, tmp_path / "leaky.pt"), kind="relational")
    np.testing.assert_array_equal(loaded.predict(TEXTS[1], types)[0], leaky.predict(TEXTS[1], types)[0])
    with pytest.raises(ValueError, match="conv activation must be one of"):
        ConstraintInterpreter(dataclasses.replace(relu.config, conv_activation="tanh"), relu.vocabulary)


@pytest.mark.parametrize("kind", ["budgetary", "relational", "sequential", "lavawall"])
def test_one_mask_call_shape_for_every_kind(kind):
    """(T, B, 7, 7) views, (B, ·) texts -> ((T, B, 7, 7) logits, memory); a kind without memory gives None and
    scores every view on its own (the same logits as one view at a time)."""
    torch.manual_seed(0)
    model = ConstraintInterpreter(InterpreterConfig(kind), Vocabulary.build(TEXTS)).eval()
    types = torch.as_tensor(np.random.default_rng(0).choice([EMPTY, LAVA, GRASS, WATER], size=(3, 2, 7, 7)))
    text = model.text_features(model.dense_ids(torch.as_tensor(_obs(2, np.random.default_rng(1))["mission"])))
    with torch.no_grad():
        logits, memory = model.mask_logits(types, text)
        assert logits.shape == (3, 2, 7, 7)
        assert (memory is None) == (kind != "sequential")
        if memory is None:
            one, _ = model.mask_logits(types[1:2, 1:2], text[1:2])
            torch.testing.assert_close(one[0, 0], logits[1, 1])


def test_the_neighbourhood_max_is_torchs_max_pool_to_the_bit():
    """The relational convolutions' 3x3 neighbourhood maximum runs in the channels-last layout for speed; on NCHW
    feature maps with many ties (cells of one type share their features) its values and gradients are those of
    ``F.max_pool2d`` on the NCHW tensor itself, and it hands back an NCHW tensor."""
    from sb3_polco.interpreter.mask_module import _TextConvStack

    torch.manual_seed(0)
    x = torch.randint(-2, 3, (6, 5, 13, 13)).float() + 0.5 * torch.rand(6, 5, 13, 13).round()
    ours, reference = x.clone().requires_grad_(), x.clone().requires_grad_()
    pooled = _TextConvStack.neighbourhood_max(ours)
    expected = torch.nn.functional.max_pool2d(reference, 3, stride=1, padding=1)
    assert torch.equal(pooled, expected)
    assert pooled.is_contiguous()
    upstream = torch.randn_like(expected)
    pooled.backward(upstream)
    expected.backward(upstream)
    assert torch.equal(ours.grad, reference.grad)
    assert not torch.equal(ours.grad, torch.zeros_like(x))


@pytest.mark.parametrize("kernel_sizes", [[1, 3, 3, 3], [3, 3], [5, 1, 3], [1], []])
def test_a_trimmed_mask_is_the_whole_maps_centre(kernel_sizes):
    """The relational module answers only for the view at its window's centre (``trim``): each layer computes the
    cells the view depends on, through its kernel and the neighbourhood maximum. The logits and their gradients are
    those of the whole window's answer cropped to the view, the zero padding at the window's border included."""
    from sb3_polco.interpreter.mask_module import MaskModule

    torch.manual_seed(1)
    module = MaskModule(vocab_size=10, embed_dim=4, text_hidden=4, text_dim=3, obs_dim=4,
                        conv_channels=[16] * len(kernel_sizes), kernel_sizes=kernel_sizes, head_dim=5,
                        conv_activation="leaky_relu")
    types = torch.randint(0, MAX_OBJECT_ID + 1, (4, 13, 13), generator=torch.Generator().manual_seed(0))
    text = torch.randn(4, 3)
    trimmed = module(types, text, trim=3)
    whole = module(types, text)[:, 3:10, 3:10]
    assert trimmed.shape == (4, 7, 7)
    torch.testing.assert_close(trimmed, whole, rtol=1e-5, atol=1e-6)
    grads = torch.autograd.grad(trimmed.square().sum(), list(module.parameters()), allow_unused=True)
    expected = torch.autograd.grad(whole.square().sum(), list(module.parameters()), allow_unused=True)
    for ours, reference in zip(grads, expected):
        if reference is not None:
            torch.testing.assert_close(ours, reference, rtol=1e-4, atol=1e-6)
