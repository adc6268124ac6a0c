"""``polco summarize``: mean ± std over runs of their evaluations, read from run folders or evaluate's JSON."""

import json
from pathlib import Path

import numpy as np
import pytest

from sb3_polco.cli.main import main
from sb3_polco.cli.summarize import aggregate, load_evaluation


def _evaluate(capsys, tmp_path, seed: int, env: str = "HazardWorld-Sequential-v0") -> str:
    """A real `polco evaluate --json` of the random agent, written to a file; returns its path."""
    assert main(["evaluate", "--env", env, "--agent", "random", "--episodes", "12", "--n-envs", "4",
                 "--text-source", "synthetic", "--seed", str(seed), "--json"]) == 0
    path = tmp_path / f"eval-{env}-{seed}.json"
    path.write_text(capsys.readouterr().out)
    return str(path)


def test_mean_and_std_over_runs_overall_and_per_key(tmp_path, capsys):
    files = [_evaluate(capsys, tmp_path, seed) for seed in (0, 1, 2)]
    summaries = [json.loads(Path(f).read_text())["summary"] for f in files]
    assert main(["summarize", *files, "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    delta_c = [s["overall"]["delta_C"] for s in summaries]
    assert len(set(delta_c)) > 1  # the seeds differ, so the std is a real one
    assert result["overall"]["delta_C"]["mean"] == pytest.approx(np.mean(delta_c))
    assert result["overall"]["delta_C"]["std"] == pytest.approx(np.std(delta_c))  # ddof 0, as the tables
    assert result["group_by"] == "key"
    key = next(iter(summaries[0]["by_key"]))
    values = [s["by_key"][key]["delta_C"] for s in summaries if key in s["by_key"]]
    assert result["groups"][key]["delta_C"]["mean"] == pytest.approx(np.mean(values))
    assert result["J_R_over_oracle"] == pytest.approx(np.mean([s["overall"]["J_R"] for s in summaries])
                                                      / np.mean([s["overall"]["oracle_J_R"] for s in summaries]))

    assert main(["summarize", *files, "--sort-groups"]) == 0
    table = capsys.readouterr().out
    assert table.count("\n| /") == 3 and "mean ± std (3 runs)" in table
    rows = [line for line in table.splitlines() if line.startswith("| ") and line.split(" | ")[0][2:] in
            result["groups"]]
    means = [float(row.split(" | ")[2]) for row in rows]
    assert len(rows) == len(result["groups"]) and means == sorted(means, reverse=True)


def test_a_train_run_folder_is_grouped_by_its_kind(tmp_path, capsys):
    """`polco train`'s eval.json groups Sequential episodes by key (not by h_C, which is 0 for every key)."""
    out = tmp_path / "run"
    assert main(["train", "--env", "HazardWorld-Sequential-v0", "--ground-truth", "--timesteps", "64", "--n-envs", "4",
                 "--eval-episodes", "6", "--text-source", "synthetic", "--out", str(out), "--json", "-q"]) == 0
    capsys.readouterr()
    summary = load_evaluation(out)
    assert set(summary) >= {"overall", "by_key"} and "by_cost_limit" not in summary
    result = aggregate({"run": summary})
    assert result["group_by"] == "key" and result["overall"]["delta_C"]["std"] == 0.0


def test_bad_inputs_are_one_line_errors(tmp_path, capsys):
    sequential = _evaluate(capsys, tmp_path, 0)
    (tmp_path / "empty").mkdir()
    (tmp_path / "notes.txt").write_text("not json")
    (tmp_path / "other.json").write_text('{"a": 1}')
    cases = {str(tmp_path / "missing"): "not found", str(tmp_path / "empty"): "has no eval.json",
             str(tmp_path / "notes.txt"): "not a JSON file", str(tmp_path / "other.json"): "no evaluation summary"}
    for path, message in cases.items():
        assert main(["summarize", path]) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1
    assert main(["summarize", sequential, sequential]) == 2
    assert "given twice" in capsys.readouterr().err


def test_runs_grouped_differently_are_averaged_overall_only(tmp_path, capsys):
    sequential = _evaluate(capsys, tmp_path, 0)
    budgetary = _evaluate(capsys, tmp_path, 0, env="HazardWorld-Budgetary-v0")
    assert main(["summarize", sequential, budgetary]) == 0
    table = capsys.readouterr().out
    assert "grouped differently" in table and "mean ± std (2 runs)" in table and "Δ_C per run" not in table
