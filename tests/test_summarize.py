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


def _write_summary(path: Path, j_r: float = 0.0, oracle: float = 0.0, groups=None) -> str:
    """An evaluation file as `polco evaluate --json` writes it, with values of one's own (no episodes played)."""
    metrics = {"J_R": j_r, "J_C": 3.0, "delta_C": 3.0, "delta_RC": j_r - 3.0, "violation_rate": 1.0, "ep_len": 200.0,
               "n_episodes": 1, "oracle_J_R": oracle}
    by = groups if groups is not None else {"1": {m: metrics[m] for m in ("J_R", "delta_C", "violation_rate")}}
    path.write_text(json.dumps({"summary": {"overall": metrics, "by_distance": by}}))
    return str(path)


def test_a_ratio_to_an_oracle_of_zero_is_not_available(tmp_path, capsys):
    """Relational episodes where even the oracle earns nothing: J_R / oracle is not a number to divide by 0."""
    files = [_write_summary(tmp_path / f"{name}.json") for name in "ab"]
    assert main(["summarize", *files, "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["J_R_over_oracle"] is None and result["oracle_J_R"]["mean"] == 0.0
    assert main(["summarize", *files]) == 0
    assert "J_R / oracle: n/a (oracle J_R 0.00)" in capsys.readouterr().out
    assert aggregate({"a": load_evaluation(_write_summary(tmp_path / "c.json", 2.0, 4.0))})["J_R_over_oracle"] == 0.5


@pytest.mark.parametrize("groups,message", [
    (5, "by_distance is 5, expected an object of groups"),
    ({"1": [1, 2]}, "by_distance.1 is [1, 2], expected an object of metrics"),
    ({"1": {"J_R": 0.0, "violation_rate": 1.0}}, "by_distance.1 lacks delta_C"),
    ({"1": {"J_R": "x", "delta_C": 1.0, "violation_rate": 1.0}}, 'by_distance.1.J_R is "x", expected a number'),
])
def test_a_malformed_group_names_the_file_and_the_field(tmp_path, capsys, groups, message):
    bad = _write_summary(tmp_path / "bad.json", groups=groups)
    assert main(["summarize", _write_summary(tmp_path / "good.json"), bad]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"polco summarize: error: {bad}: {message}") and err.count("\n") == 1


def test_a_non_numeric_overall_metric_names_the_file_and_the_field(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    _write_summary(bad)
    data = json.loads(bad.read_text())
    data["summary"]["overall"]["delta_C"] = "x"
    bad.write_text(json.dumps(data))
    assert main(["summarize", str(bad)]) == 2
    err = capsys.readouterr().err
    assert f"{bad}: overall.delta_C is \"x\", expected a number" in err and err.count("\n") == 1


def test_one_run_given_under_two_names_is_refused(tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    _write_summary(run / "eval.json")
    for other in (f"{run}/eval.json", f"{run}/", f"{tmp_path}/./run"):
        assert main(["summarize", str(run), other]) == 2
        err = capsys.readouterr().err
        assert f"{other!r} is the same evaluation as {str(run)!r}" in err and err.count("\n") == 1
