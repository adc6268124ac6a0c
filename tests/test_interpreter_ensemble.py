"""Deep ensembles of interpreters: the averaged prediction, save/load, pre-training and bad input."""


import numpy as np
import pytest
import torch

from sb3_polco.envs.constants import EMPTY, GRASS, LAVA, WATER
from sb3_polco.interpreter import (
    ConstraintInterpreter,
    PretrainSettings,
    default_config,
    load_interpreter,
    pretrain,
    save_interpreter,
)
from sb3_polco.interpreter.ensemble import SequentialMaskEnsemble
from sb3_polco.interpreter.stage1 import pretrain_ensemble
from sb3_polco.text import HashingTokenizer, SyntheticTextSource, Vocabulary

TEXTS = ["Do not touch the lava more than 3 times.", "Stay off the water.", "Walk on grass at most twice."]


def _members(kind="budgetary", n=3, texts=TEXTS):
    vocabulary = Vocabulary.build(texts)
    models = []
    for seed in range(n):
        torch.manual_seed(seed)
        models.append(ConstraintInterpreter(default_config(kind), vocabulary).eval())
    return models


def _views(n=5, seed=0):
    return torch.from_numpy(np.random.default_rng(seed).choice([EMPTY, LAVA, GRASS, WATER], size=(n, 7, 7)))


@pytest.mark.parametrize("kind", ["budgetary", "relational"])
def test_ensemble_averages_member_probabilities_and_budgets(kind):
    members = _members(kind)
    ensemble = ConstraintInterpreter.ensemble(members)
    assert ensemble.config.members == 3
    types = _views()
    for text in TEXTS:
        probs = [m.predict(text, types)[0] for m in members]
        budgets = [m.predict(text, types)[1] for m in members]
        got_probs, got_budget = ensemble.predict(text, types)
        np.testing.assert_allclose(got_probs, np.mean(probs, axis=0), atol=1e-6)
        assert got_budget == pytest.approx(np.mean(budgets), abs=1e-5)
        # Not just member 0: the members disagree, so the mean differs from each of them.
        assert min(np.abs(got_probs - p).max() for p in probs) > 1e-3


def test_ensemble_step_api_and_save_load(tmp_path):
    ensemble = ConstraintInterpreter.ensemble(_members())
    path = save_interpreter(ensemble, tmp_path / "ensemble.pt")
    loaded = load_interpreter(path, kind="budgetary")
    assert loaded.config.members == 3
    obs = {"image": np.zeros((2, 7, 7, 3), dtype=np.uint8), "mission": np.zeros((2, 64), dtype=np.int64)}
    obs["image"][..., 0] = _views(2).numpy()
    obs["mission"][:] = [HashingTokenizer().encode(TEXTS[0]), HashingTokenizer().encode(TEXTS[1])]
    a = ensemble.step(None, obs)
    b = loaded.step(None, obs)
    assert a.text.shape == (2, 3 * ensemble.config.text_dim)
    assert torch.equal(a.mask, b.mask) and torch.equal(a.cost_limit, b.cost_limit)


def test_ensemble_bad_input():
    members = _members()
    with pytest.raises(ValueError, match="at least 2"):
        ConstraintInterpreter.ensemble(members[:1])
    other_vocabulary = _members(n=1, texts=["avoid the water"])[0]
    with pytest.raises(ValueError, match="vocabulary"):
        ConstraintInterpreter.ensemble([members[0], other_vocabulary])
    with pytest.raises(ValueError, match="itself an ensemble"):
        ConstraintInterpreter.ensemble([ConstraintInterpreter.ensemble(members), members[0]])


@pytest.mark.parametrize("kind", ["budgetary", "relational"])
def test_pessimistic_reading_takes_the_most_cautious_member(kind):
    """``ensemble_reading = "pessimistic"``: the largest member probability per cell, the smallest member budget."""
    members = _members(kind)
    ensemble = ConstraintInterpreter.ensemble(members)
    ensemble.ensemble_reading = "pessimistic"
    assert ensemble.ensemble_reading == "pessimistic"
    types = _views()
    for text in TEXTS:
        probs = np.stack([m.predict(text, types)[0] for m in members])
        budgets = [m.predict(text, types)[1] for m in members]
        got_probs, got_budget = ensemble.predict(text, types)
        np.testing.assert_allclose(got_probs, probs.max(axis=0), atol=1e-6)
        assert got_budget == pytest.approx(min(budgets), abs=1e-5)
        assert (got_probs - probs.mean(axis=0)).max() > 1e-3  # not the mean
    ensemble.ensemble_reading = "mean"
    np.testing.assert_allclose(ensemble.predict(TEXTS[0], types)[0],
                               np.mean([m.predict(TEXTS[0], types)[0] for m in members], axis=0), atol=1e-6)


def test_ensemble_reading_bad_input():
    members = _members()
    ensemble = ConstraintInterpreter.ensemble(members)
    with pytest.raises(ValueError, match="ensemble_reading='cautious'; expected one of mean, pessimistic"):
        ensemble.ensemble_reading = "cautious"
    with pytest.raises(ValueError, match="this interpreter is one model"):
        members[0].ensemble_reading = "pessimistic"
    members[0].ensemble_reading = "mean"  # a single model reads the mean: accepted
    assert members[0].ensemble_reading == "mean" and ensemble.ensemble_reading == "mean"


SEQUENTIAL_TEXTS = ["After walking on grass, do not touch water.", "Avoid lava until you have stepped on water."]


def _sequential_trajectory(steps=12, n=2, seed=0):
    """Observations, actions and episode starts of ``n`` envs (random views; one env restarts midway)."""
    rng = np.random.default_rng(seed)
    missions = np.stack([HashingTokenizer().encode(SEQUENTIAL_TEXTS[i % 2]) for i in range(n)])
    for t in range(steps):
        image = np.zeros((n, 7, 7, 3), dtype=np.uint8)
        image[..., 0] = _views(n, seed=seed + t).numpy()
        starts = np.zeros(n, dtype=bool) if t else np.ones(n, dtype=bool)
        if t == steps // 2:
            starts[0] = True
        yield {"image": image, "mission": missions}, rng.integers(0, 3, n), starts


def test_sequential_ensemble_averages_members_along_a_trajectory(tmp_path):
    members = _members("sequential", texts=SEQUENTIAL_TEXTS)
    ensemble = ConstraintInterpreter.ensemble(members)
    loaded = load_interpreter(save_interpreter(ensemble, tmp_path / "seq.pt"), kind="sequential")
    assert isinstance(loaded.mask_module, SequentialMaskEnsemble) and loaded.config.members == 3
    states = [None] * len(members)
    ens_state = loaded_state = None
    for obs, actions, starts in _sequential_trajectory():
        states = [m.step(s, obs, actions, starts) for m, s in zip(members, states)]
        ens_state = ensemble.step(ens_state, obs, actions, starts)
        loaded_state = loaded.step(loaded_state, obs, actions, starts)
        masks = torch.stack([s.mask for s in states])
        torch.testing.assert_close(ens_state.mask, masks.mean(dim=0), atol=1e-6, rtol=0)
        assert torch.equal(ens_state.mask, loaded_state.mask)
        # One shared memory: the visited types, the same as every member's.
        assert all(torch.equal(ens_state.hidden[0], s.hidden[0]) for s in states)
    assert (masks - masks.mean(dim=0)).abs().max() > 1e-3  # the members disagree: not just member 0


def test_sequential_pessimistic_reading_along_a_trajectory():
    members = _members("sequential", texts=SEQUENTIAL_TEXTS)
    ensemble = ConstraintInterpreter.ensemble(members)
    ensemble.ensemble_reading = "pessimistic"
    states = [None] * len(members)
    ens_state = None
    for obs, actions, starts in _sequential_trajectory():
        states = [m.step(s, obs, actions, starts) for m, s in zip(members, states)]
        ens_state = ensemble.step(ens_state, obs, actions, starts)
        masks = torch.stack([s.mask for s in states])
        torch.testing.assert_close(ens_state.mask, masks.max(dim=0).values, atol=1e-6, rtol=0)
    assert (masks.max(dim=0).values - masks.mean(dim=0)).max() > 1e-3


@pytest.mark.parametrize("kind", ["budgetary", "sequential"])
def test_pretrain_ensemble_member_zero_is_the_single_model(kind):
    settings = PretrainSettings(
        kind, trajectories=40, rollout_length=10, epochs=1, batch_trajectories=8, seed=4, threads=1
    )
    single, _ = pretrain(settings, source=SyntheticTextSource(kind), progress=False, log=None)
    ensemble, report = pretrain_ensemble(settings, 2, source=SyntheticTextSource(kind), progress=False, log=None)
    assert [r["settings"]["seed"] for r in report["members"]] == [4, 5]
    for (name, x), (_, y) in zip(single.mask_module.state_dict().items(),
                                 ensemble.mask_module.members[0].state_dict().items(), strict=True):
        assert torch.equal(x, y), name
    alone = ensemble.member(0)
    types = _views()
    text = "avoid the lava" if kind == "budgetary" else "after grass, do not touch water"
    for got, want in zip(alone.predict(text, types), single.predict(text, types), strict=True):
        np.testing.assert_array_equal(got, want)
    with pytest.raises(ValueError, match="out of range"):
        ensemble.member(2)
    with pytest.raises(ValueError, match="not an ensemble"):
        single.member(0)
    second = ensemble.mask_module.members[1].state_dict()
    assert any(not torch.equal(x, second[k]) for k, x in single.mask_module.state_dict().items())
    assert set(report["validation"]) >= {"acc", "auc", "mse"}


def test_polco_train_pretrains_an_ensemble_in_the_run_folder(tmp_path, capsys):
    """`polco train --pretrain-members 2`: Stage 1 makes a 2-member ensemble (seeds S, S + 1) in OUT/interpreter.pt,
    the agent hosts it, and run.json records the setting."""
    import json

    from sb3_polco.cli.main import main
    from sb3_polco.interpreter.io import load_interpreter

    out = tmp_path / "run"
    args = ["train", "--timesteps", "32", "--n-envs", "2", "--pretrain-trajectories", "8", "--eval-episodes", "2",
            "--text-source", "synthetic", "--hyperparams", "n_steps:16", "batch_size:32", "--seed", "3",
            "--pretrain-members", "2", "--out", str(out), "--json", "-q"]
    assert main(args) == 0
    capsys.readouterr()
    interpreter = load_interpreter(out / "interpreter.pt")
    assert interpreter.config.members == 2
    assert json.loads((out / "run.json").read_text())["pretrain_members"] == 2
    from sb3_polco import PCPO

    assert PCPO.load(out / "model.zip").policy.interpreter.config.members == 2
    # A run folder's ensemble of the same settings is used again, not pre-trained a second time.
    again = tmp_path / "again"
    again.mkdir()
    (again / "interpreter.pt").write_bytes((out / "interpreter.pt").read_bytes())
    assert main([*args[:-4], "--out", str(again)]) == 0
    assert "using the interpreter pre-trained earlier" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([*args[:-4], "--pretrain-members", "0", "--out", str(tmp_path / "bad")])
    assert "--pretrain-members: expected a positive integer" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()
