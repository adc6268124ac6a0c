"""The constraint kind as a type; an interpreter or a model of another constraint kind is refused, naming both
kinds; a run folder's cached interpreter is reused only when its Stage-1 settings are the run's."""

import io
import json

import pytest
import torch

from sb3_polco.cli.main import main
from sb3_polco.cli.training import TrainSettings, load_model, train
from sb3_polco.constraints import KINDS, Constraint, Kind, all_keys, check_compatible_kind, parse_key
from sb3_polco.envs import HazardWorldVecEnv, kind_of
from sb3_polco.interpreter.io import load_interpreter, read_payload, save_interpreter
from sb3_polco.interpreter.kinds import KIND_SETTINGS
from sb3_polco.interpreter.model import ConstraintInterpreter, InterpreterConfig
from sb3_polco.text import SyntheticTextSource, Vocabulary

SYNTHETIC = ["--text-source", "synthetic"]


@pytest.fixture(scope="module")
def budgetary_run(tmp_path_factory):
    """A tiny Budgetary run with its own Stage 1: OUT/interpreter.pt and OUT/model.zip."""
    out = tmp_path_factory.mktemp("budgetary")
    train(TrainSettings(n_envs=2, timesteps=32, eval_episodes=2, text_source="synthetic", pretrain_trajectories=8,
                        algo_kwargs={"n_steps": 16, "batch_size": 32}, out=str(out)), progress=False)
    return out


def test_a_kind_is_a_name_checked_once():
    assert Kind("sequential") is Kind.SEQUENTIAL and Kind(Kind.SEQUENTIAL) is Kind.SEQUENTIAL
    with pytest.raises(ValueError, match="unknown constraint kind 'lava'; expected one of budgetary, relational"):
        Kind("lava")
    # it stays the string users and files know
    assert Kind.BUDGETARY == "budgetary" and {"budgetary": 1}[Kind.BUDGETARY] == 1
    assert f"{Kind.LAVAWALL}" == str(Kind.LAVAWALL) == "lavawall" and f"{Kind.LAVAWALL:>9}" == " lavawall"
    assert json.dumps({"kind": Kind.RELATIONAL}) == '{"kind": "relational"}'
    assert ", ".join(KINDS) == "budgetary, relational, sequential, lavawall"


def test_every_part_gets_the_type():
    """Where a kind enters (an env id, an env, a text source, a constraint, an interpreter), it becomes a Kind."""
    assert kind_of("HazardWorld-Lavawall-v0") is Kind.LAVAWALL
    assert HazardWorldVecEnv("relational", 1, seed=0, text_source="synthetic").kind is Kind.RELATIONAL
    assert SyntheticTextSource("sequential").kind is Kind.SEQUENTIAL
    assert Constraint("budgetary", "lava", budget=2).kind is Kind.BUDGETARY
    assert parse_key("relational", "water3").kind is Kind.RELATIONAL
    assert InterpreterConfig("lavawall").kind is Kind.LAVAWALL


def test_what_differs_per_kind():
    assert [len(all_keys(kind)) for kind in Kind] == [18, 12, 15, 6]
    assert all_keys("lavawall") == [f"lava{h}" for h in range(6)]
    assert parse_key("relational", "grass3") == Constraint("relational", "grass", distance=3)
    assert parse_key("budgetary", "grass3") == Constraint("budgetary", "grass", budget=3)
    assert [kind.components for kind in Kind] == [("entity", "budget"), ("entity", "distance"),
                                                  ("entity", "trigger", "mode"), ("entity", "budget")]
    assert [kind.texts for kind in Kind] == [Kind.BUDGETARY, Kind.RELATIONAL, Kind.SEQUENTIAL, Kind.BUDGETARY]
    assert [kind.group_by for kind in Kind] == ["cost_limit", "distance", "key", "cost_limit"]
    assert set(KIND_SETTINGS) == set(Kind)  # the interpreter's per-kind table covers every kind
    assert InterpreterConfig("relational").kernel_sizes == [1, 3, 3, 3]


def test_interpreter_files_hold_the_kind_as_a_plain_string(tmp_path):
    """``torch.load(weights_only=True)`` refuses a pickled Kind, so files must hold its name."""
    buffer = io.BytesIO()
    torch.save({"kind": Kind.BUDGETARY}, buffer)
    buffer.seek(0)
    with pytest.raises(Exception, match="Weights only load failed"):
        torch.load(buffer, weights_only=True)  # why the plain string matters
    source = SyntheticTextSource("sequential")
    model = ConstraintInterpreter(InterpreterConfig("sequential"), Vocabulary.build([t for _, t in source.pairs()]))
    path = save_interpreter(model, tmp_path / "i.pt", info={"settings": {"kind": Kind.SEQUENTIAL}})
    assert type(read_payload(path)["kind"]) is str
    assert load_interpreter(path, kind="sequential").kind is Kind.SEQUENTIAL


def test_compatible_kinds():
    check_compatible_kind("lavawall", "budgetary", "x")  # the paper's transfer test
    check_compatible_kind("relational", None, "x")  # unknown: an old model
    with pytest.raises(ValueError, match="x was trained for budgetary constraints, the env has relational ones"):
        check_compatible_kind("relational", "budgetary", "x")


def test_the_model_keeps_its_kind(budgetary_run):
    model = load_model("pcpo", budgetary_run / "model.zip", kind="budgetary")
    assert model.env_kind == "budgetary"
    load_model("pcpo", budgetary_run / "model.zip", kind="lavawall")
    with pytest.raises(ValueError, match="trained for budgetary constraints, the env has sequential ones"):
        load_model("pcpo", budgetary_run / "model.zip", kind="sequential")


def test_train_refuses_an_interpreter_of_another_kind(budgetary_run, tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["train", "--env", "HazardWorld-Relational-v0", "--interpreter", str(budgetary_run / "interpreter.pt"),
                 "--timesteps", "32", "--out", str(out), *SYNTHETIC])
    err = capsys.readouterr().err
    assert code == 2 and "trained for budgetary constraints, the env has relational ones" in err
    assert not out.exists()


@pytest.mark.parametrize("command", [
    ["evaluate", "--episodes", "2"],
    ["train", "--timesteps", "32"],  # continuing: -i below
])
def test_commands_refuse_a_model_of_another_kind(budgetary_run, tmp_path, capsys, command):
    model = str(budgetary_run / "model.zip")
    args = [*command, "--env", "HazardWorld-Relational-v0", *SYNTHETIC]
    args += ["--model", model] if command[0] == "evaluate" else ["-i", model, "--out", str(tmp_path / "run"),
                                                                 "--n-envs", "2"]
    assert main(args) == 2
    assert "trained for budgetary constraints, the env has relational ones" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_a_cached_interpreter_of_other_settings_is_not_reused(budgetary_run, tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    cached = out / "interpreter.pt"
    cached.write_bytes((budgetary_run / "interpreter.pt").read_bytes())
    args = ["train", "--timesteps", "32", "--n-envs", "2", "--eval-episodes", "2", "--out", str(out), *SYNTHETIC,
            "--hyperparams", "n_steps:16", "batch_size:32"]
    # Another Stage-1 budget: refused without --overwrite, the cached file untouched.
    before = cached.read_bytes()
    assert main([*args, "--pretrain-trajectories", "9"]) == 2
    assert "trajectories 8 instead of 9" in capsys.readouterr().err
    assert cached.read_bytes() == before and not (out / "model.zip").exists()
    # An ensemble asked for where one model was pre-trained: refused the same way.
    assert main([*args, "--pretrain-trajectories", "8", "--pretrain-members", "2"]) == 2
    assert "members 1 instead of 2" in capsys.readouterr().err
    assert cached.read_bytes() == before and not (out / "model.zip").exists()
    # The same settings: reused (no second Stage 1).
    assert main([*args, "--pretrain-trajectories", "8"]) == 0
    assert "using the interpreter pre-trained earlier" in capsys.readouterr().err
    assert cached.read_bytes() == before


def test_a_cached_interpreter_of_an_older_config_version_is_pre_trained_again(budgetary_run, tmp_path, capsys):
    """A file from before a config default changed (here: a version-4 file, which repairs every unknown word) has
    the same Stage-1 settings but reads otherwise; it is not reused as if it were current."""
    import torch

    from sb3_polco.interpreter.io import load_interpreter
    from sb3_polco.interpreter.model import CONFIG_VERSION

    out = tmp_path / "run"
    out.mkdir()
    cached = out / "interpreter.pt"
    payload = torch.load(budgetary_run / "interpreter.pt", weights_only=True)
    payload["config"]["version"] = 4
    del payload["config"]["repair_spares_wordpieces"]
    torch.save(payload, cached)
    before = cached.read_bytes()
    args = ["train", "--timesteps", "32", "--n-envs", "2", "--eval-episodes", "2", "--out", str(out), *SYNTHETIC,
            "--hyperparams", "n_steps:16", "batch_size:32", "--pretrain-trajectories", "8"]
    assert main(args) == 2
    assert f"config version 4 instead of {CONFIG_VERSION}" in capsys.readouterr().err
    assert cached.read_bytes() == before and not (out / "model.zip").exists()
    assert main([*args, "--overwrite"]) == 0
    assert "pre-training again" in capsys.readouterr().err
    assert load_interpreter(cached).config.to_dict()["version"] == CONFIG_VERSION


def test_evaluating_on_other_texts_than_the_training_ones_warns(budgetary_run, data_dir, capsys):
    model = load_model("pcpo", budgetary_run / "model.zip")
    assert model.env_texts == "synthetic"
    with pytest.warns(UserWarning, match="trained on synthetic texts and is evaluated on crowd:"):
        assert main(["evaluate", "--model", str(budgetary_run / "model.zip"), "--episodes", "2", "--data-dir",
                     str(data_dir)]) == 0
    assert "test split of the crowd:" in capsys.readouterr().out
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the same texts: no warning
        assert main(["evaluate", "--model", str(budgetary_run / "model.zip"), "--episodes", "2", *SYNTHETIC]) == 0
