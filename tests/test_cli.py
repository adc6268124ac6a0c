"""The ``polco`` command line, the evaluation helpers and the env benchmark, on tiny budgets."""

import json
import subprocess
import sys

import pytest
import torch

from sb3_polco.cli.bench import bench_env, format_table
from sb3_polco.cli.main import main


def test_rollout_oracle_json(capsys):
    assert main(["rollout", "--env", "HazardWorld-Budgetary-v0", "--agent", "oracle", "--episodes", "3",
                 "--text-source", "synthetic", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    overall = result["summary"]["overall"]
    assert overall["n_episodes"] == 3 and len(result["episodes"]) == 3
    assert overall["J_R"] == overall["oracle_J_R"]  # the oracle reaches its own ceiling
    assert all(e["cost"] <= e["cost_limit"] for e in result["episodes"])
    assert overall["delta_RC"] == overall["J_R"] - max(0.0, overall["delta_C"])


def test_rollout_random_is_deterministic_and_prints_a_table(capsys):
    args = ["rollout", "--env", "HazardWorld-Relational-v0", "--episodes", "2", "--text-source", "synthetic",
            "--seed", "3"]
    assert main([*args, "--json"]) == 0
    first = capsys.readouterr().out
    assert main([*args, "--json"]) == 0
    assert capsys.readouterr().out == first
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "| all | 2 |" in out and "mission:" in out and "legend: # wall  L lava" in out


def test_rollout_group_by_key_and_png(tmp_path, capsys):
    png = tmp_path / "start.png"
    assert main(["rollout", "--env", "HazardWorld-Lavawall-v0", "--episodes", "2", "--group-by", "key",
                 "--text-source", "synthetic", "--render-png", str(png), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)["summary"]
    assert set(summary["by_key"]) <= {"lava0", "lava2", "lava4"}
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bad_arguments_exit_with_a_message(capsys):
    with pytest.raises(SystemExit):
        main(["rollout", "--episodes", "0"])
    assert "positive integer" in capsys.readouterr().err
    assert main(["rollout", "--data-dir", "/no/such/folder", "--episodes", "1"]) == 2
    assert "/no/such/folder" in capsys.readouterr().err


def test_module_entry_point_help():
    out = subprocess.run([sys.executable, "-m", "sb3_polco", "--help"], capture_output=True, text=True, check=True)
    assert "rollout" in out.stdout and "bench" in out.stdout


def test_bench_env_rows():
    rows = bench_env(n_steps=300, vec_sizes=(1, 4), repeats=1, text_source="synthetic")
    assert [row.name.split()[0] for row in rows] == ["MiniGrid", "HazardWorld-Budgetary-v0", "HazardWorldVecEnv",
                                                    "HazardWorldVecEnv"]
    assert all(row.steps_per_second > 0 for row in rows)
    assert format_table(rows).count("\n") == len(rows) + 1


def test_evaluate_agent_json_and_breakdown(capsys):
    args = ["evaluate", "--env", "HazardWorld-Relational-v0", "--agent", "oracle", "--episodes", "6", "--n-envs", "3",
            "--text-source", "synthetic", "--json"]
    assert main(args) == 0
    first = json.loads(capsys.readouterr().out)["summary"]
    assert first["overall"]["n_episodes"] == 6 and set(first["by_distance"]) <= {"0", "1", "2", "3"}
    assert first["overall"]["J_R"] == first["overall"]["oracle_J_R"] and first["overall"]["delta_C"] <= 0
    assert main(args) == 0
    assert json.loads(capsys.readouterr().out)["summary"] == first  # deterministic for a seed
    assert main(["evaluate", "--episodes", "2"]) == 2
    assert "--model FILE or --agent" in capsys.readouterr().err


def test_evaluate_threads_sets_torch_threads(capsys):
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        assert main(["evaluate", "--env", "HazardWorld-Budgetary-v0", "--agent", "random", "--episodes", "2",
                     "--n-envs", "2", "--text-source", "synthetic", "--threads", "1", "--json"]) == 0
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(before)
    capsys.readouterr()


def test_evaluate_ensemble_reading_plays_the_model_read_that_way(tmp_path, capsys):
    """`polco evaluate --ensemble-reading pessimistic` on a model trained with the mean plays the episodes of the same
    weights trained with the pessimistic reading, and back; an agent or a model without an interpreter is refused."""
    from sb3_polco import PCPO
    from sb3_polco.envs import HazardWorldVecEnv
    from sb3_polco.interpreter.model import ConstraintInterpreter, default_config
    from sb3_polco.text import SyntheticTextSource, Vocabulary

    source = SyntheticTextSource("budgetary")
    vocabulary = Vocabulary.build([t for key in source.keys for t in source.texts(key)])
    members = []
    for seed in range(2):
        torch.manual_seed(seed)
        members.append(ConstraintInterpreter(default_config("budgetary"), vocabulary).eval())
    for reading in ("mean", "pessimistic"):  # the same weights (seed 0), read two ways
        PCPO("PolcoPolicy", HazardWorldVecEnv("budgetary", 2, seed=0), n_steps=8, seed=0,
             policy_kwargs=dict(interpreter=ConstraintInterpreter.ensemble(members), ensemble_reading=reading),
             ).save(tmp_path / reading)

    def episodes(name, *extra):
        assert main(["evaluate", "--model", str(tmp_path / f"{name}.zip"), "--episodes", "8", "--n-envs", "4",
                     "--text-source", "synthetic", "--json", "--episodes-out", *extra]) == 0
        return json.loads(capsys.readouterr().out)["episodes"]

    pessimistic = episodes("pessimistic")
    assert episodes("mean", "--ensemble-reading", "pessimistic") == pessimistic
    assert episodes("mean") != pessimistic
    assert episodes("pessimistic", "--ensemble-reading", "mean") == episodes("mean")
    assert main(["evaluate", "--agent", "oracle", "--ensemble-reading", "mean", "--episodes", "2"]) == 2
    assert "--agent oracle has none" in capsys.readouterr().err
    PCPO("PolcoPolicy", HazardWorldVecEnv("budgetary", 2, seed=0), n_steps=8,
         policy_kwargs=dict(ground_truth=True)).save(tmp_path / "truth")
    assert main(["evaluate", "--model", str(tmp_path / "truth.zip"), "--ensemble-reading", "mean", "--episodes", "2",
                 "--text-source", "synthetic"]) == 2
    assert "reads no interpreter (the true M_C)" in capsys.readouterr().err


def test_evaluate_mask_costly_actions_plays_the_model_shielded(tmp_path, capsys):
    """`polco evaluate --mask-costly-actions` plays the episodes of the same weights trained with the shield; with the
    true M_C no episode overspends; an agent and a CFPolicy model are refused."""
    from sb3_polco import PCPO
    from sb3_polco.envs import HazardWorldVecEnv

    for shield in (False, True):  # the same weights, built with and without the shield
        PCPO("PolcoPolicy", HazardWorldVecEnv("relational", 2, seed=0), n_steps=8, seed=0,
             policy_kwargs=dict(ground_truth=True, mask_costly_actions=shield)).save(tmp_path / f"shield-{shield}")

    def episodes(name, *extra):
        assert main(["evaluate", "--env", "HazardWorld-Relational-v0", "--model", str(tmp_path / f"{name}.zip"),
                     "--episodes", "8", "--n-envs", "4", "--text-source", "synthetic", "--json", "--episodes-out",
                     *extra]) == 0
        return json.loads(capsys.readouterr().out)["episodes"]

    shielded = episodes("shield-True")
    assert episodes("shield-False", "--mask-costly-actions") == shielded != episodes("shield-False")
    assert all(e["cost"] == 0 for e in shielded)
    assert main(["evaluate", "--agent", "oracle", "--mask-costly-actions", "--episodes", "2"]) == 2
    assert "--agent oracle is none" in capsys.readouterr().err
    PCPO("CFPolicy", HazardWorldVecEnv("relational", 2, seed=0), n_steps=8).save(tmp_path / "cf")
    assert main(["evaluate", "--env", "HazardWorld-Relational-v0", "--model", str(tmp_path / "cf.zip"),
                 "--mask-costly-actions", "--episodes", "2", "--text-source", "synthetic"]) == 2
    assert "holds a ConstraintFusionPolicy, which reads no M̂_C" in capsys.readouterr().err


def test_evaluate_mask_self_triggers_plays_the_marked_mask(tmp_path, capsys):
    """A ground-truth model reads the env's M_C: `--mask-self-triggers` gives it the marked one (synthetic Sequential
    texts, a fifth of them self-triggering), so shielded it keeps off those cells from the start and acts otherwise;
    the JSON records the option."""
    from sb3_polco import PCPO
    from sb3_polco.envs import HazardWorldVecEnv

    PCPO("PolcoPolicy", HazardWorldVecEnv("sequential", 2, seed=0), n_steps=8, seed=0,
         policy_kwargs=dict(ground_truth=True)).save(tmp_path / "truth")

    def played(*extra):
        assert main(["evaluate", "--env", "HazardWorld-Sequential-v0", "--model", str(tmp_path / "truth.zip"),
                     "--episodes", "16", "--n-envs", "4", "--text-source", "synthetic", "--json", "--episodes-out",
                     *extra]) == 0
        return json.loads(capsys.readouterr().out)

    marked, current = played("--mask-self-triggers", "--mask-costly-actions"), played("--mask-costly-actions")
    assert marked["env_kwargs"] == {"mask_self_triggers": True} and current["env_kwargs"] == {}
    assert marked["episodes"] != current["episodes"]


def test_train_end_to_end_tiny(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["train", "--env", "HazardWorld-Budgetary-v0", "--timesteps", "64", "--n-envs", "4",
            "--pretrain-trajectories", "8", "--eval-episodes", "4", "--text-source", "synthetic", "--out", str(out),
            "--json"]
    assert main(args) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["overall"]["n_episodes"] == 4 and summary["timesteps"] >= 64
    assert {p.name for p in out.iterdir()} >= {"interpreter.pt", "model.zip", "tb", "eval.json", "run.json"}
    assert list((out / "tb" / "dashboard").glob("events*"))  # the custom-scalars layout, from the start
    assert main(args) == 2  # an existing model is never overwritten
    assert "exists" in capsys.readouterr().err
    # polco evaluate --seed 10000 replays train()'s own evaluation, whatever torch's global generator holds
    evaluate = ["evaluate", "--model", str(out / "model.zip"), "--episodes", "4", "--seed", "10000", "--text-source",
                "synthetic", "--json"]
    for _ in range(2):
        torch.rand(5)
        assert main(evaluate) == 0
        assert json.loads(capsys.readouterr().out)["summary"] == {k: summary[k] for k in ("overall", "by_cost_limit")}


def test_train_with_bad_data_writes_nothing(tmp_path, capsys):
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "budgetary-train.json").write_text("{not json")
    out = tmp_path / "run"
    assert main(["train", "--data-dir", str(tmp_path / "data"), "--out", str(out), "--timesteps", "64"]) == 2
    assert "budgetary-train.json" in capsys.readouterr().err
    assert not out.exists()


def test_train_refuses_a_bad_device_before_writing(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--device", "gpu", "--out", str(out), "--timesteps", "64", "--ground-truth"]) == 2
    err = capsys.readouterr().err
    assert "device='gpu'" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_train_says_what_happens_per_update_and_stage1_accuracy(tmp_path, capsys):
    args = ["train", "--timesteps", "64", "--n-envs", "4", "--pretrain-trajectories", "8", "--eval-episodes", "2",
            "--text-source", "synthetic", "--hyperparams", "n_steps:8", "batch_size:32"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 0
    err = capsys.readouterr().err
    assert "Stage 1 done in" in err and "cell accuracy" in err
    lines = [line for line in err.splitlines() if line.startswith("update ")]
    assert [line.split()[1] for line in lines] == ["1/2", "2/2"]
    assert "32 steps (50%)" in lines[0] and "steps/s" in lines[0]
    assert main([*args, "--out", str(tmp_path / "b"), "-q"]) == 0
    assert not [line for line in capsys.readouterr().err.splitlines() if line.startswith(("update ", "Stage 1"))]


def test_evaluate_per_text(capsys):
    """--group-by mission: one group per constraint text, the groups' episodes adding up to all of them."""
    assert main(["evaluate", "--env", "HazardWorld-Sequential-v0", "--agent", "random", "--episodes", "12",
                 "--n-envs", "4", "--text-source", "synthetic", "--group-by", "mission", "--json"]) == 0
    output = json.loads(capsys.readouterr().out)
    groups = output["summary"]["by_mission"]
    assert len(groups) > 1 and all(" " in text for text in groups)  # sentences, not keys
    assert sum(g["n_episodes"] for g in groups.values()) == 12
