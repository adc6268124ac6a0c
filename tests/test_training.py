"""``training.train`` continuing a saved model (``polco train --trained-agent``), and refusing bad settings before it
writes anything, on tiny budgets."""

import json
import shutil

import pytest
import torch

from sb3_polco import PCPO, TRPO
from sb3_polco.cli.main import main
from sb3_polco.cli.training import TrainSettings, continuation_seed, train

TINY = dict(n_envs=2, timesteps=64, eval_episodes=2, text_source="synthetic")


def _params(path):
    return {k: v.clone() for k, v in PCPO.load(path, device="cpu").policy.state_dict().items()}


@pytest.fixture(scope="module")
def first_leg(tmp_path_factory):
    out = tmp_path_factory.mktemp("first")
    summary = train(TrainSettings(ground_truth=True, algo_kwargs={"n_steps": 32, "batch_size": 32}, out=str(out),
                                  **TINY), progress=False)
    return out / "model.zip", summary


def test_continuing_adds_steps_and_keeps_the_model_settings(first_leg, tmp_path):
    model_path, first = first_leg
    runs = []
    for name in ("a", "b"):
        settings = TrainSettings(trained_agent=str(model_path), out=str(tmp_path / name), **TINY)
        runs.append(train(settings, progress=False))
    assert runs[0]["timesteps"] == first["timesteps"] + 64
    assert runs[0]["settings"]["ground_truth"] is True  # taken from the model, recorded in run.json/eval.json
    continued = PCPO.load(tmp_path / "a" / "model.zip", device="cpu")
    assert continued.n_steps == 32 and continued.policy.ground_truth
    before, after, again = _params(model_path), _params(tmp_path / "a" / "model.zip"), _params(
        tmp_path / "b" / "model.zip")
    assert any(not torch.equal(before[k], after[k]) for k in before)  # it trained
    assert all(torch.equal(after[k], again[k]) for k in after)  # deterministic for the seed
    assert runs[0]["overall"] == runs[1]["overall"]


def test_a_continuations_run_json_records_what_it_keeps_from_the_model(first_leg, tmp_path):
    model_path, _ = first_leg
    train(TrainSettings(trained_agent=str(model_path), out=str(tmp_path / "run"), **TINY), progress=False)
    recorded = json.loads((tmp_path / "run" / "run.json").read_text())
    assert recorded["algo_kwargs"] == {} and recorded["policy_kwargs"] == {}  # the settings gave none
    kept = recorded["trained_agent_model"]
    assert kept["algorithm"]["algorithm"] == "PCPO" and kept["algorithm"]["n_steps"] == 32
    assert kept["policy"]["ground_truth"] is True and kept["policy"]["ensemble_reading"] == "mean"
    assert "trained_agent_model" not in json.loads((model_path.parent / "run.json").read_text())


def test_continuation_seed_depends_on_seed_and_steps():
    assert continuation_seed(0, 100) == continuation_seed(0, 100)
    assert len({continuation_seed(0, 100), continuation_seed(1, 100), continuation_seed(0, 200), 0}) == 4


@pytest.mark.parametrize("change, message", [
    ({"n_envs": 3}, "n_envs=2"),
    ({"algo": "trpo"}, "holds a PCPO model"),
    ({"policy": "CFPolicy"}, "has policy PolcoPolicy"),
    ({"algo_kwargs": {"n_steps": 8}}, "cannot be combined with trained_agent"),
])
def test_a_mismatched_continuation_is_refused_before_writing(first_leg, tmp_path, change, message):
    settings = TrainSettings(**{**TINY, "trained_agent": str(first_leg[0]), "out": str(tmp_path / "run"), **change})
    with pytest.raises(ValueError, match=message):
        train(settings, progress=False)
    assert not (tmp_path / "run").exists()


def test_loading_with_another_algorithm_names_the_saved_one(first_leg):
    with pytest.raises(ValueError, match="holds a PCPO model, not TRPO"):
        TRPO.load(first_leg[0])


def test_default_hyperparameters_are_polco_trains():
    from sb3_polco import default_hyperparameters

    pcpo = default_hyperparameters("pcpo", 50, "budgetary")
    assert pcpo["n_steps"] * 50 == 5_000 and pcpo["cost_gamma"] == 1.0 and pcpo["cost_limit_margin"] == 0.6
    assert pcpo["constraint"] == "relative"
    # No margin where every h_C is 0 (no policy would be feasible), none for the baselines.
    assert "cost_limit_margin" not in default_hyperparameters("pcpo", 50, "relational")
    assert "constraint" not in default_hyperparameters("pcpo", 50, "sequential")
    assert default_hyperparameters("pcpo", 50, "sequential")["n_steps"] * 50 == 10_000  # Budgetary's batch only
    assert "cost_limit_margin" not in default_hyperparameters("fpo", 50, "budgetary")
    trpo = default_hyperparameters("trpo", 100)
    assert trpo["n_steps"] == 100 and "cost_gamma" not in trpo
    with pytest.raises(ValueError, match="algo="):
        default_hyperparameters("ppo")


def _contents(folder):
    return {str(path.relative_to(folder)): path.read_bytes() for path in sorted(folder.rglob("*")) if path.is_file()}


@pytest.mark.parametrize("options, message", [
    (["--ground-truth", "--hyperparams", "n_steps:32", "batch_size:32", "gamma:2"],
     "--hyperparams: gamma=2; expected a number in (0, 1]"),
    (["--ground-truth", "--hyperparams", "n_steps:32", "policy_kwargs:{net_arch:[-1]}"],
     "--hyperparams: policy_kwargs.net_arch=[-1]"),
    (["--ground-truth", "--n-envs", "1", "--hyperparams", "n_steps:1"], "the pcpo model cannot be built from these settings"),
    (["--policy", "CFPolicy", "--interpreter", "INTERPRETER", "--hyperparams", "n_steps:32", "batch_size:32"],
     "interpreter applies to PolcoPolicy only"),
])
def test_a_refused_overwrite_leaves_a_finished_run_as_it_was(first_leg, tmp_path, options, message, capsys):
    """--overwrite on a finished run with settings that are refused (by their checks, or when the model is built):
    run.json, model.zip, eval.json and tb/ are left byte for byte."""
    out = tmp_path / "run"
    shutil.copytree(first_leg[0].parent, out)
    before = _contents(out)
    assert {"run.json", "model.zip", "eval.json"} <= set(before) and any(name.startswith("tb/") for name in before)
    if "INTERPRETER" in options:
        _save_untrained_interpreter(tmp_path / "interpreter.pt")
        options = [str(tmp_path / "interpreter.pt") if option == "INTERPRETER" else option for option in options]
    assert main(["train", "--timesteps", "64", "--n-envs", "2", "--eval-episodes", "2", "--text-source", "synthetic",
                 "-q", "--out", str(out), "--overwrite", *options]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.splitlines()) == 1
    assert _contents(out) == before


def _save_untrained_interpreter(path):
    from sb3_polco.interpreter.io import save_interpreter
    from sb3_polco.interpreter.model import ConstraintInterpreter, InterpreterConfig
    from sb3_polco.text import SyntheticTextSource, Vocabulary

    source = SyntheticTextSource("budgetary")
    model = ConstraintInterpreter(InterpreterConfig("budgetary"), Vocabulary.build([t for _, t in source.pairs()]))
    save_interpreter(model, path, info={"settings": {"kind": "budgetary"}})


def test_a_model_that_cannot_be_built_is_refused_before_stage1(tmp_path, capsys):
    """A run that pre-trains its interpreter builds a stand-in model first: a setting that cannot build fails before
    Stage 1 (minutes at the default budget) and before OUT/interpreter.pt and OUT/run.json are written."""
    out = tmp_path / "run"
    assert main(["train", "--timesteps", "64", "--n-envs", "1", "--pretrain-trajectories", "8", "--eval-episodes", "2",
                 "--text-source", "synthetic", "-q", "--hyperparams", "n_steps:1", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "the pcpo model cannot be built from these settings" in err and "Stage 1" not in err
    assert not out.exists()


def test_the_largest_seed_trains_and_polco_evaluate_replays_its_evaluation(tmp_path, capsys):
    import json

    from sb3_polco.cli.arguments import MAX_TRAIN_SEED

    out = tmp_path / "run"
    summary = train(TrainSettings(ground_truth=True, seed=MAX_TRAIN_SEED, algo_kwargs={"n_steps": 32, "batch_size": 32},
                                  out=str(out), **TINY), progress=False)
    assert summary["evaluation"]["seed"] == MAX_TRAIN_SEED + 10_000
    assert main(["evaluate", "--model", str(out / "model.zip"), "--seed", str(summary["evaluation"]["seed"]),
                 "--episodes", "2", "--text-source", "synthetic", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["summary"]["overall"] == summary["overall"]


def test_stage1_learns_the_mask_the_training_env_shows(tmp_path):
    """With env_kwargs mask_self_triggers, the run's Stage 1 learns that mask, and an interpreter pre-trained on the
    other mask is not taken for it."""
    import dataclasses

    from sb3_polco.cli.training import _stage1_differences, _stage1_settings
    from sb3_polco.interpreter.io import save_interpreter
    from sb3_polco.interpreter.stage1 import pretrain_members

    plain = TrainSettings(env="HazardWorld-Sequential-v0", pretrain_trajectories=8, text_source="synthetic")
    masked = dataclasses.replace(plain, env_kwargs={"mask_self_triggers": True})
    plain.check()
    masked.check()
    assert [_stage1_settings(s).mask_self_triggers for s in (plain, masked)] == [False, True]
    quick = dataclasses.replace(_stage1_settings(plain), rollout_length=10, epochs=1)
    model, report = pretrain_members(quick, text_source="synthetic", progress=False)
    path = save_interpreter(model, tmp_path / "interpreter.pt", info=report)
    assert _stage1_differences(path, _stage1_settings(plain), plain) == ""
    assert _stage1_differences(path, _stage1_settings(masked), masked) == "mask_self_triggers False instead of True"
