"""An interpreter or a model of another constraint kind is refused, naming both kinds; a run folder's cached
interpreter is reused only when its Stage-1 settings are the run's."""

import pytest

from sb3_polco.cli.main import main
from sb3_polco.cli.training import TrainSettings, load_model, train
from sb3_polco.constraints import check_compatible_kind

SYNTHETIC = ["--text-source", "synthetic"]


@pytest.fixture(scope="module")
def budgetary_run(tmp_path_factory):
    """A tiny Budgetary run with its own Stage 1: OUT/interpreter.pt and OUT/model.zip."""
    out = tmp_path_factory.mktemp("budgetary")
    train(TrainSettings(n_envs=2, timesteps=32, eval_episodes=2, text_source="synthetic", pretrain_trajectories=8,
                        algo_kwargs={"n_steps": 16, "batch_size": 32}, out=str(out)), progress=False)
    return out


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
    # The same settings: reused (no second Stage 1).
    assert main([*args, "--pretrain-trajectories", "8"]) == 0
    assert "using the interpreter pre-trained earlier" in capsys.readouterr().err
    assert cached.read_bytes() == before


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
