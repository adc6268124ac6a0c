"""``polco pretrain`` / ``polco interpreter-eval`` (registered by sb3_polco.cli.interpreter_commands)."""

import json

import pytest
import torch

from sb3_polco.cli.interpreter_commands import main
from sb3_polco.constraints import all_keys
from sb3_polco.text import SyntheticTextSource


def _constraint_file(tmp_path, kind):
    source = SyntheticTextSource(kind, "test")
    path = tmp_path / f"{kind}-synthetic.json"
    path.write_text(json.dumps({key: source.texts(key)[:3] for key in all_keys(kind)}))
    return path


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "b.pt"
    argv = [
        "pretrain",
        "--kind",
        "budgetary",
        "--text-source",
        "synthetic",
        "--out",
        str(out),
        "--trajectories",
        "30",
        "--rollout-length",
        "10",
        "--epochs",
        "1",
        "--batch-trajectories",
        "8",
        "--threads",
        "1",
        "--json",
    ]
    assert main(argv) == 0
    return out


def test_pretrain_then_eval_json(tiny_model, tmp_path, capsys):
    capsys.readouterr()
    constraints = _constraint_file(tmp_path, "budgetary")
    argv = [
        "interpreter-eval",
        "--model",
        str(tiny_model),
        "--constraints",
        str(constraints),
        "--kind",
        "budgetary",
        "--maps",
        "12",
        "--rollout-length",
        "10",
        "--json",
        "--per-key",
    ]
    assert main(argv) == 0
    result = json.loads(capsys.readouterr().out)
    assert {"acc", "auc", "mse", "n_maps", "per_key"} <= set(result) and result["n_maps"] == 12
    assert 0 <= result["acc"] <= 1


def test_rule_based_eval(data_dir, capsys):
    argv = [
        "interpreter-eval",
        "--model",
        "rule",
        "--data-dir",
        str(data_dir),
        "--constraints",
        str(data_dir / "relational-test.json"),
        "--kind",
        "relational",
        "--maps",
        "20",
        "--rollout-length",
        "20",
        "--json",
    ]
    assert main(argv) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["mse"] == 0 and 0.5 < result["auc"] <= 1


def test_errors_are_reported_not_raised(tiny_model, tmp_path, capsys):
    constraints = _constraint_file(tmp_path, "budgetary")
    assert (
        main(
            [
                "interpreter-eval",
                "--model",
                str(tiny_model),
                "--constraints",
                str(constraints),
                "--kind",
                "sequential",
                "--maps",
                "2",
            ]
        )
        == 2
    )
    assert "budgetary interpreter, but a sequential one" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"lava7": ["Avoid lava"]}))
    assert main(["interpreter-eval", "--model", str(tiny_model), "--constraints", str(bad), "--kind", "budgetary"]) == 2
    err = capsys.readouterr().err
    assert "bad.json" in err and "lava7" in err
    assert (
        main(
            [
                "interpreter-eval",
                "--model",
                str(tmp_path / "none.pt"),
                "--constraints",
                str(constraints),
                "--kind",
                "budgetary",
            ]
        )
        == 2
    )
    assert "not found" in capsys.readouterr().err


def test_pretrain_members_writes_an_ensemble(tmp_path, capsys):
    from sb3_polco.interpreter import load_interpreter

    out = tmp_path / "ensemble.pt"
    argv = ["pretrain", "--kind", "budgetary", "--text-source", "synthetic", "--out", str(out), "--trajectories", "30",
            "--rollout-length", "10", "--epochs", "1", "--batch-trajectories", "8", "--threads", "1", "--members", "2",
            "--json"]
    assert main(argv) == 0
    report = json.loads(capsys.readouterr().out)
    assert [member["settings"]["seed"] for member in report["members"]] == [0, 1]
    assert load_interpreter(out, kind="budgetary").config.members == 2
    zero = [str(tmp_path / "zero.pt") if arg == str(out) else arg for arg in argv[:-3]] + ["--members", "0"]
    assert main(zero) == 2 and not (tmp_path / "zero.pt").exists()
    assert "--members must be >= 1" in capsys.readouterr().err

    # interpreter-eval --member K scores one member alone, as the library's member(K) does.
    from sb3_polco.interpreter.evaluation import evaluate_interpreter
    from sb3_polco.interpreter.text_source import DictTextSource

    constraints = tmp_path / "texts.json"
    source = SyntheticTextSource("budgetary")
    constraints.write_text(json.dumps({key: source.texts(key)[:2] for key in source.keys}))
    evaluate = ["interpreter-eval", "--model", str(out), "--constraints", str(constraints), "--kind", "budgetary",
                "--maps", "20", "--rollout-length", "10", "--threads", "1", "--json"]
    scores = []
    for member in ([], ["--member", "0"], ["--member", "1"]):
        assert main(evaluate + member) == 0
        scores.append(json.loads(capsys.readouterr().out))
    alone = evaluate_interpreter(load_interpreter(out, kind="budgetary").member(1), "budgetary",
                                 DictTextSource.from_file(constraints, "budgetary"), n_maps=20, rollout_length=10)
    assert scores[2]["auc"] == alone["auc"] and scores[2]["member"] == 1
    assert len({round(score["mse"], 9) for score in scores}) == 3  # three different models
    assert main([*evaluate, "--member", "2"]) == 2
    assert "out of range for 2 members" in capsys.readouterr().err


def test_interpreter_join_equals_pretraining_the_ensemble(tmp_path, capsys):
    """Members pre-trained apart on one split and joined give `pretrain --members K` again; other splits are
    refused before anything is written."""
    from sb3_polco.interpreter import load_interpreter

    tiny = ["--kind", "budgetary", "--text-source", "synthetic", "--trajectories", "30", "--rollout-length", "10",
            "--epochs", "1", "--batch-trajectories", "8", "--threads", "1", "--json"]
    paths = {name: str(tmp_path / f"{name}.pt") for name in ("s0", "s1", "s2", "s3", "ens", "joined", "three", "bad")}
    for name, extra in (("s0", ["--seed", "0"]), ("s1", ["--seed", "1", "--split-seed", "0"]),
                        ("s2", ["--seed", "2", "--split-seed", "0"]), ("s3", ["--seed", "3"]),
                        ("ens", ["--seed", "0", "--members", "2"])):
        assert main(["pretrain", *tiny, "--out", paths[name], *extra]) == 0
        pretrained = json.loads(capsys.readouterr().out)  # the last: the --members 2 report
    join = ["interpreter-join", "--kind", "budgetary", "--text-source", "synthetic", "--threads", "1", "--json"]
    assert main([*join, "--out", paths["joined"], paths["s0"], paths["s1"]]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["validation"] == pretrained["validation"]
    joined, ensemble = load_interpreter(paths["joined"]), load_interpreter(paths["ens"])
    for (name, x), (_, y) in zip(joined.state_dict().items(), ensemble.state_dict().items(), strict=True):
        assert torch.equal(x, y), name
    # An ensemble file is split into its members.
    assert main([*join, "--out", paths["three"], paths["ens"], paths["s2"]]) == 0
    assert load_interpreter(paths["three"]).config.members == 3
    capsys.readouterr()
    # Seed 3 held out other texts (its own split seed): refused, nothing written.
    assert main([*join, "--out", paths["bad"], paths["s0"], paths["s3"]]) == 2
    assert "member 1 was pre-trained with split_seed=3" in capsys.readouterr().err
    # The ensemble's member 1 is s1: one model twice, refused.
    assert main([*join, "--out", paths["bad"], paths["ens"], paths["s1"]]) == 2
    assert f"{paths['ens']} (member 1) and {paths['s1']} have identical weights" in capsys.readouterr().err
    assert not (tmp_path / "bad.pt").exists()


def test_interpreter_join_refuses_one_model_twice(tiny_model, tmp_path, capsys):
    """The same file twice, a copy of it, and the same seed pre-trained again are one model, not an ensemble."""
    import shutil

    copy = tmp_path / "copy.pt"
    shutil.copy(tiny_model, copy)
    again = tmp_path / "again.pt"  # as pre-trained again with other threads: the same settings, other numerics
    payload = torch.load(tiny_model, weights_only=True)
    payload["state_dict"]["threshold_module.head.2.bias"] += 1e-6
    torch.save(payload, again)
    out = tmp_path / "e.pt"
    join = ["interpreter-join", "--kind", "budgetary", "--text-source", "synthetic", "--threads", "1", "--out", str(out)]
    for members, message in (
        ([str(tiny_model), str(tiny_model.parent / ".." / tiny_model.parent.name / "b.pt")], "are the same file"),
        ([str(tiny_model), str(copy)], f"{tiny_model} and {copy} have identical weights"),
        ([str(tiny_model), str(again)], f"{tiny_model} and {again} were pre-trained with the same settings and seed 0"),
    ):
        capsys.readouterr()
        assert main([*join, *members]) == 2
        err = capsys.readouterr().err
        assert message in err and err.startswith("polco interpreter-join: error: ") and err.count("\n") == 1
        assert not out.exists()


@pytest.mark.parametrize(("option", "value", "message"), [
    ("--lr", "nan", "--lr must be a finite number > 0, got nan"),
    ("--lr", "inf", "--lr must be a finite number > 0, got inf"),
    ("--lr", "0", "--lr must be a finite number > 0, got 0.0"),
    ("--lr", "-1", "--lr must be a finite number > 0, got -1.0"),
    ("--active-weight", "-1", "--active-weight must be a finite number >= 0, got -1.0"),
    ("--active-weight", "nan", "--active-weight must be a finite number >= 0, got nan"),
])
def test_pretrain_refuses_a_bad_float_option_before_anything_runs(option, value, message, tmp_path, capsys):
    out = tmp_path / "m.pt"
    argv = ["pretrain", "--kind", "budgetary", "--text-source", "synthetic", "--out", str(out), "--trajectories", "4",
            "--rollout-length", "5", "--epochs", "1", "--threads", "1", "--json", option, value]
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.err == f"polco pretrain: error: {message}\n" and captured.out == ""  # no rollout bar either
    assert not out.exists()


def test_pretrain_refuses_weights_that_diverged(tmp_path, capsys):
    """A finite but huge learning rate makes the loss NaN: Stage 1 stops with a message, and no file is written."""
    out = tmp_path / "m.pt"
    argv = ["pretrain", "--kind", "budgetary", "--text-source", "synthetic", "--out", str(out), "--trajectories", "10",
            "--rollout-length", "20", "--epochs", "2", "--batch-trajectories", "4", "--threads", "1", "--json",
            "--lr", "1e30"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "polco pretrain: error: pretrain budgetary: " in err and "the weights diverged at the mask learning rate " \
        "lr=1e+30" in err and "Traceback" not in err
    assert not out.exists()


def test_pretrain_seen_map_switch(tmp_path, capsys):
    from sb3_polco.interpreter import load_interpreter

    tiny = ["--kind", "relational", "--text-source", "synthetic", "--trajectories", "20", "--rollout-length", "10",
            "--epochs", "1", "--batch-trajectories", "8", "--threads", "1", "--json"]
    for flag, seen in (([], True), (["--no-seen-map"], False)):
        out = tmp_path / f"relational-{seen}.pt"
        assert main(["pretrain", *tiny, "--out", str(out), *flag]) == 0
        assert load_interpreter(out, kind="relational").config.seen_map is seen
    capsys.readouterr()
    bad = tmp_path / "sequential.pt"
    assert main(["pretrain", *tiny[:1], "sequential", *tiny[2:], "--out", str(bad), "--seen-map"]) == 2
    assert not bad.exists() and "seen_map is for masks" in capsys.readouterr().err


def test_a_damaged_interpreter_file_is_named_in_one_line(tiny_model, tmp_path, capsys):
    """Not torch's several lines on weights_only, nor its list of every missing weight: one line naming the file."""
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(tiny_model.read_bytes()[:300])
    mismatched = tmp_path / "mismatched.pt"
    payload = torch.load(tiny_model, weights_only=True)
    payload["state_dict"] = {f"old.{name}": value for name, value in payload["state_dict"].items()}
    torch.save(payload, mismatched)
    out = tmp_path / "e.pt"
    n = len(payload["state_dict"])
    for path, message in (
        (corrupt, f"{corrupt} is not an interpreter file (not a torch file, or a damaged one)"),
        (mismatched, f"{mismatched} does not match its config: {n} missing and {n} unexpected weights, e.g. missing "),
    ):
        assert main(["interpreter-join", "--kind", "budgetary", "--text-source", "synthetic", "--out", str(out),
                     str(tiny_model), str(path)]) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"polco interpreter-join: error: {message}") and err.count("\n") == 1
        assert not out.exists()


def test_pretrain_and_eval_follow_the_mask_self_triggers_option(tmp_path, capsys, monkeypatch):
    """--mask-self-triggers: every Stage-1 rollout is labelled with that mask, the report records it, and
    interpreter-eval scores against it on request."""
    import sb3_polco.interpreter.stage1 as stage1

    masks_asked = []
    real_collect = stage1.collect_rollouts

    def collect(*args, **kwargs):
        masks_asked.append(kwargs.get("mask_self_triggers", False))
        return real_collect(*args, **kwargs)

    monkeypatch.setattr(stage1, "collect_rollouts", collect)
    out = tmp_path / "s.pt"
    argv = ["pretrain", "--kind", "sequential", "--text-source", "synthetic", "--out", str(out), "--trajectories",
            "20", "--rollout-length", "10", "--epochs", "1", "--batch-trajectories", "8", "--threads", "1",
            "--mask-self-triggers", "--json"]
    assert main(argv) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["settings"]["mask_self_triggers"] is True
    assert masks_asked == [True, True]  # the fitting and the validation rollouts

    evaluate = ["interpreter-eval", "--model", str(out), "--constraints", str(_constraint_file(tmp_path, "sequential")),
                "--kind", "sequential", "--maps", "90", "--rollout-length", "10", "--threads", "1", "--per-key", "--json"]
    scores = []
    for option in ([], ["--mask-self-triggers"]):
        assert main(evaluate + option) == 0
        scores.append(json.loads(capsys.readouterr().out))
    assert [score["mask_self_triggers"] for score in scores] == [False, True]
    # One model on the same maps: only the labels of the three keys whose trigger is their own entity differ.
    same = {key for key in scores[0]["per_key"] if scores[0]["per_key"][key] == scores[1]["per_key"][key]}
    assert set(scores[0]["per_key"]) - same == {"alavalava", "agrassgrass", "awaterwater"}


def test_join_refuses_members_of_two_masks(tmp_path, capsys):
    paths = []
    for seed, option in ((0, []), (1, ["--mask-self-triggers"])):
        paths.append(str(tmp_path / f"m{seed}.pt"))
        assert main(["pretrain", "--kind", "sequential", "--text-source", "synthetic", "--out", paths[-1],
                     "--trajectories", "20", "--rollout-length", "10", "--epochs", "1", "--batch-trajectories", "8",
                     "--threads", "1", "--seed", str(seed), "--split-seed", "0", "--json", *option]) == 0
    capsys.readouterr()
    out = tmp_path / "joined.pt"
    assert main(["interpreter-join", "--kind", "sequential", "--text-source", "synthetic", "--out", str(out),
                 *paths]) == 2
    assert "mask_self_triggers=True" in capsys.readouterr().err and not out.exists()
