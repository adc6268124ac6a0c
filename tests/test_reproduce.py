"""``polco reproduce``: tables expand into the right jobs, a tiny run writes the results files, a second
invocation redoes nothing, a half-finished job is moved aside and redone, and the Ray backend writes the same
files. Every training run is one update of 4 envs x 8 steps on synthetic texts."""

import json
import os
import platform
import shutil
import subprocess
import sys

import pytest

from sb3_polco.cli.training import TrainSettings
from sb3_polco.interpreter.sentence_model import PACKAGE, installed_version
from sb3_polco.reproduce import JobsFailed, Options, get_table, run
from sb3_polco.reproduce.commands import main
from sb3_polco.reproduce.jobs import expand
from sb3_polco.reproduce.runner import plan
from sb3_polco.reproduce.transport import pack, unpack
from sb3_polco.runtime import cpu_description

needs_lm = pytest.mark.skipif(installed_version() is None, reason=f"{PACKAGE} not installed (the lm extra)")

TINY = dict(timesteps=32, n_envs=4, eval_episodes=8, text_source="synthetic", algo_kwargs={"n_steps": 8, "batch_size": 32},
            pretrain_trajectories=4, pretrain_epochs=1, pretrain_rollout_length=20)


def tiny(**changes) -> Options:
    return Options(**{**TINY, **changes})


def mtimes(folder):
    return {p.relative_to(folder): p.stat().st_mtime_ns for p in sorted(folder.rglob("*")) if p.is_file()}


# --------------------------------------------------------------------------- the tables as jobs
@pytest.mark.parametrize("name", ["table2a", "table2b", "table2c", "fig5b"])
def test_baseline_tables_expand_to_every_method_and_seed(name):
    pretrainings, jobs = expand(get_table(name), Options(seeds=[0, 3]))
    assert [(j.method.slug, j.seed) for j in jobs] == [
        (slug, seed) for seed in (0, 3) for slug in ("rw", "cf-trpo", "cf-pcpo", "pn-trpo", "pn-fpo", "polco", "oracle")
    ]
    by_name = {job.name: job for job in jobs}
    expected = {"cf-trpo": ("trpo", "CFPolicy"), "cf-pcpo": ("pcpo", "CFPolicy"), "pn-trpo": ("trpo", "PolcoPolicy"),
                "pn-fpo": ("fpo", "PolcoPolicy"), "polco": ("pcpo", "PolcoPolicy")}
    for slug, (algo, policy) in expected.items():
        settings = by_name[f"{slug}-s3"].settings
        assert (settings["algo"], settings["policy"], settings["seed"]) == (algo, policy, 3)
        assert settings["out"] == f"{name}/{slug}-s3"
        assert settings["timesteps"] == 2_000_000 and settings["eval_episodes"] == 5000
        TrainSettings(**{**settings, "interpreter": None}).check()  # every key is a TrainSettings argument
    train_kind = {"table2a": "budgetary", "table2b": "relational", "table2c": "sequential", "fig5b": "budgetary"}[name]
    assert by_name["polco-s0"].settings["interpreter"] == f"interpreters/{train_kind}.pt"
    assert by_name["cf-pcpo-s0"].settings["interpreter"] is None
    assert [p.kind for p in pretrainings] == [train_kind]
    assert by_name["rw-s0"].settings["agent"] == "random" and by_name["oracle-s3"].settings["agent"] == "oracle"
    # Every method of a seed is evaluated on the same episodes, train()'s own seed.
    assert by_name["rw-s3"].settings["seed"] == 10_003
    group_by, eval_kind = {"table2a": ("cost_limit", "budgetary"), "table2b": ("distance", "relational"),
                           "table2c": ("key", "sequential"), "fig5b": ("cost_limit", "lavawall")}[name]
    assert by_name["rw-s0"].settings["group_by"] == group_by and by_name["rw-s0"].settings["kind"] == eval_kind
    evaluation = by_name["polco-s0"].evaluation
    if name == "table2a":
        assert evaluation is None  # train()'s eval.json is already per h_C on the test split
    else:
        assert (evaluation["kind"], evaluation["group_by"], evaluation["seed"]) == (eval_kind, group_by, 10_000)
    if name == "fig5b":
        assert by_name["polco-s0"].settings["env_kwargs"] == {"keys": [f"lava{h}" for h in range(6)]}
        assert evaluation["env_kwargs"] == {}  # Lavawall's own h_C 0, 2, 4


def test_ablation_switches_reach_the_policy():
    pretrainings, jobs = expand(get_table("table2d"), Options(seeds=[1]))
    assert pretrainings == []  # every ablation runs on the ground truth
    kwargs = {job.method.slug: job.settings["policy_kwargs"] for job in jobs}
    assert kwargs == {"gt": {}, "gt-no-mask": {"use_mask": False}, "gt-no-budget-mask": {"use_budget_mask": False},
                      "gt-no-threshold-embedding": {"use_threshold_embedding": False}}
    assert all(job.settings["ground_truth"] and job.settings["algo"] == "pcpo" for job in jobs)

    from sb3_polco import PCPO, HazardWorldVecEnv

    settings = TrainSettings(**next(j for j in jobs if j.method.slug == "gt-no-mask").settings)
    model = PCPO(settings.policy, HazardWorldVecEnv("budgetary", 2, text_source="synthetic"), n_steps=8,
                 policy_kwargs={**settings.policy_kwargs, "ground_truth": True})
    assert model.policy.polco_options["use_mask"] is False
    assert model.policy.polco_options["use_budget_mask"] is True


def test_interpreter_table_and_learning_check_expand():
    pretrainings, jobs = expand(get_table("fig4a"), Options(seeds=[0], methods=["rule", "interpreter"]))
    assert [p.kind for p in pretrainings] == ["budgetary", "relational", "sequential"]
    assert [j.name for j in jobs] == ["interpreter-s0", "rule-s0"]  # table order, whatever --methods says
    assert jobs[0].interpreters == [f"interpreters/{k}.pt" for k in ("budgetary", "relational", "sequential")]
    assert jobs[1].interpreters == [] and jobs[1].settings["model"] == "rule"
    assert expand(get_table("fig4a"), Options(methods=["rule"]))[0] == []  # the baseline needs no Stage 1

    _, jobs = expand(get_table("learning_check"), Options(seeds=[0, 1, 2]))
    assert [(j.settings["algo"], j.seed) for j in jobs] == [(a, s) for s in (0, 1, 2) for a in ("pcpo", "trpo")]


# --------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(("argv", "message"), [
    (["table9"], "unknown table 'table9'; expected one of table2a"),
    (["table2a", "--methods", "rw", "ppo"], "table table2a has no method 'ppo'; expected one of rw, cf-trpo"),
])
def test_unknown_tables_and_methods_are_named(argv, message, tmp_path, capsys):
    assert main([*argv, "--out", str(tmp_path / "out")]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(("seed", "message"), [("one", "got 'one'"), ("-1", "got -1"), ("1.5", "got '1.5'")])
def test_seeds_that_are_not_integers_are_named(seed, message, tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["table2a", "--seeds", "0", seed, "--out", str(tmp_path / "out")])
    assert f"seeds must be non-negative integers (e.g. --seeds 0 1 2), {message}" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("seeds", [["0"], [1.5], [True], [], 0, [2, 2], [2**64], [2**31 - 10_000]])
def test_bad_seeds_in_the_api(seeds, tmp_path):
    with pytest.raises(ValueError, match="seed"):
        run("table2a", tiny(methods=["rw"], seeds=seeds), out=tmp_path, log=None)


@pytest.mark.parametrize("seed", [str(2**64), str(2**31 - 10_000)])
def test_a_seed_out_of_range_is_named_before_any_job_runs(seed, tmp_path, capsys):
    """The evaluation seed is 10,000 + seed: a larger seed failed in every job, with a traceback, after Stage 1."""
    with pytest.raises(SystemExit) as exit_:
        main(["table2a", "--methods", "rw", "--seeds", "0", seed, "--text-source", "synthetic", "--eval-episodes", "8",
              "--out", str(tmp_path / "out")])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert f"seeds must be from 0 to 2,147,473,647 (the evaluation seed is 10,000 + seed, below 2**31), got {seed}" in err
    assert "Traceback" not in err and not (tmp_path / "out").exists()


@pytest.mark.parametrize("where", ["table2a/notes.txt", "table2a/polco-s0-old", "table2a/ppo-s0", "readme.md",
                                   "interpreters/budgetary.pt.bak"])
def test_a_file_the_runner_did_not_write_stops_it(where, tmp_path):
    stray = tmp_path / where
    stray.parent.mkdir(parents=True, exist_ok=True)
    stray.mkdir() if stray.name.endswith(("-old", "-s0")) else stray.write_text("mine")
    with pytest.raises(ValueError, match="not written by `polco reproduce`") as error:
        run("table2a", tiny(methods=["rw"]), out=tmp_path)
    assert str(stray) in str(error.value)
    assert not (tmp_path / "table2a" / "rw-s0").exists() and not (tmp_path / ".lock").exists()


def test_dry_run_lists_the_jobs_and_writes_nothing(tmp_path, capsys):
    assert main(["table2d", "--dry-run", "--seeds", "0", "1", "--out", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    for name in ("gt-s0", "gt-no-mask-s0", "gt-no-budget-mask-s1", "gt-no-threshold-embedding-s1"):
        assert f"table2d/{name} " in out
    assert "{'use_mask': False}" in out and out.count(": run") == 8
    assert not (tmp_path / "out").exists()


def test_a_live_lock_stops_a_second_invocation_and_a_stale_one_is_taken_over(tmp_path):
    tmp_path.joinpath(".lock").write_text(json.dumps({"host": platform.node(), "pid": os.getpid()}))
    with pytest.raises(FileExistsError, match="in use by another `polco reproduce`"):
        run("table2a", tiny(methods=["rw"]), out=tmp_path, log=None)
    gone = subprocess.Popen(["true"])
    gone.wait()
    tmp_path.joinpath(".lock").write_text(json.dumps({"host": platform.node(), "pid": gone.pid}))
    results = run("table2a", tiny(methods=["rw"], seeds=[0]), out=tmp_path, log=None)
    assert results["counts"]["ran"] == 1 and not tmp_path.joinpath(".lock").exists()


@pytest.mark.parametrize("content", ["", "{}", "[1]", "not json"])
def test_an_empty_or_damaged_lock_is_named_with_how_to_clear_it(content, tmp_path, capsys):
    tmp_path.joinpath(".lock").write_text(content)
    assert main(["table2a", "--methods", "rw", "--seeds", "0", "--text-source", "synthetic", "--eval-episodes", "8",
                 "--out", str(tmp_path)]) == 2
    lock = tmp_path / ".lock"
    assert capsys.readouterr().err == (
        f"polco reproduce: error: {lock} is empty or damaged (no pid and host of a `polco reproduce`): if no other "
        f"`polco reproduce` uses {tmp_path}, delete {lock} and run again\n")
    assert sorted(p.name for p in tmp_path.iterdir()) == [".lock"] and lock.read_text() == content


def test_the_ray_backend_without_ray_names_the_extra(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    with pytest.raises(ImportError, match=r"pip install 'sb3_polco\[ray\]'"):
        run("table2a", tiny(methods=["rw"]), out=tmp_path / "out", ray_address="auto", log=None)
    assert not (tmp_path / "out").exists()


def test_an_archive_cannot_write_outside_its_folder(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "f").write_text("x")
    data = pack(tmp_path, ["a"])
    with pytest.raises(ValueError, match="outside"):
        unpack(data, tmp_path / "elsewhere", ["b"])


# --------------------------------------------------------------------------- a tiny real run, resumed
@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """table2a with RW and PN w/ TRPO (tiny Stage 1), seeds 0 and 1, one job at a time in this process."""
    import torch

    threads = torch.get_num_threads()
    out = tmp_path_factory.mktemp("reproduce")
    results = run("table2a", tiny(methods=["rw", "pn-trpo"], seeds=[0, 1]), out=out, log=None)
    torch.set_num_threads(threads)
    return out, results


def test_a_tiny_run_writes_the_results_files(tiny_run):
    out, results = tiny_run
    assert results["counts"] == {"ran": 4, "evaluated": 0, "read back": 0, "failed": 0}
    on_disk = json.loads((out / "table2a" / "results.json").read_text())
    assert [j["name"] for j in on_disk["jobs"]] == ["rw-s0", "pn-trpo-s0", "rw-s1", "pn-trpo-s1"]
    assert [m["name"] for m in on_disk["methods"]] == ["RW", "PN w/ TRPO"]
    for job in on_disk["jobs"]:
        assert job["status"] == "ran" and set(job["summary"]) == {"overall", "by_cost_limit"}
        assert job["summary"]["overall"]["n_episodes"] == 8 and job["wall_s"] > 0
    trained = on_disk["jobs"][1]
    assert trained["timesteps"] == 32 and trained["settings"]["algo_kwargs"] == {"n_steps": 8, "batch_size": 32}
    assert trained["settings"]["interpreter"] == "interpreters/budgetary.pt"
    assert {"train_s", "eval_s"} <= set(trained["timings"])
    # mean ± std over the seeds
    pn = on_disk["methods"][1]
    values = [j["summary"]["overall"]["J_R"] for j in on_disk["jobs"] if j["slug"] == "pn-trpo"]
    assert pn["seeds"] == [0, 1] and pn["overall"]["J_R"]["values"] == values
    assert pn["overall"]["J_R"]["mean"] == pytest.approx(sum(values) / 2) and pn["timesteps"] == 32
    assert on_disk["interpreters"]["budgetary"]["settings"]["trajectories"] == 4

    markdown = (out / "table2a" / "results.md").read_text()
    assert f"Machine: {cpu_description()}, " in markdown  # the CPU's family tells two "AMD EPYC" VMs apart
    header = next(line for line in markdown.splitlines() if line.startswith("| method"))
    assert header.startswith("| method | seeds | J_R ↑ | Δ_C ↓ | Δ_RC ↑ | J_R ↑ h_C=")
    assert header.endswith("| env steps per run | wall time per run |")
    rows = [line for line in markdown.splitlines() if line.startswith("| ") and not line.startswith("| method")]
    assert [row.split(" | ")[0] for row in rows] == ["| RW", "| PN w/ TRPO"]
    assert rows[1].split(" | ")[2] == f"{pn['overall']['J_R']['mean']:.2f} ± {pn['overall']['J_R']['std']:.2f}"
    assert "| 32 |" in rows[1] and "| — |" in rows[0]  # env steps: RW is not trained
    assert f"{os.cpu_count()} CPUs (os.cpu_count())" in markdown


def test_a_second_invocation_redoes_nothing(tiny_run):
    out, _ = tiny_run
    before = mtimes(out / "table2a") | {"interpreter": (out / "interpreters" / "budgetary.pt").stat().st_mtime_ns}
    results = run("table2a", tiny(methods=["rw", "pn-trpo"], seeds=[0, 1]), out=out, log=None)
    assert results["counts"] == {"ran": 0, "evaluated": 0, "read back": 4, "failed": 0}
    after = mtimes(out / "table2a") | {"interpreter": (out / "interpreters" / "budgetary.pt").stat().st_mtime_ns}
    changed = {str(k) for k in before if before[k] != after[k]}
    assert changed == {"results.json", "results.md"}
    with pytest.raises(ValueError, match="written with timesteps=32, but this invocation asks for timesteps=64"):
        run("table2a", tiny(methods=["pn-trpo"], seeds=[0], timesteps=64), out=out, log=None)


def _copy(tiny_run, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(tiny_run[0], out)  # the runs record paths relative to OUT: a copy is a valid OUT
    return out


def test_a_failed_job_is_reported_moved_aside_and_redone(tiny_run, tmp_path, monkeypatch):
    out = _copy(tiny_run, tmp_path)
    import sb3_polco.cli.training

    def crash(settings, **kwargs):
        (out / settings.out).mkdir(parents=True)
        (out / settings.out / "run.json").write_text("{}")
        raise RuntimeError("killed mid-run")

    monkeypatch.setattr(sb3_polco.cli.training, "train", crash)
    with pytest.raises(JobsFailed, match="table2a/pn-trpo-s2"):
        run("table2a", tiny(methods=["rw", "pn-trpo"], seeds=[0, 1, 2]), out=out, log=None)
    results = json.loads((out / "table2a" / "results.json").read_text())
    assert {j["name"]: j["status"] for j in results["jobs"]}["pn-trpo-s2"] == "failed"
    assert "killed mid-run" in results["jobs"][-1]["error"]
    assert results["counts"] == {"ran": 1, "evaluated": 0, "read back": 4, "failed": 1}
    assert "| PN w/ TRPO | 2 (1 failed) |" in (out / "table2a" / "results.md").read_text()

    monkeypatch.undo()
    before = mtimes(out / "table2a" / "pn-trpo-s0")
    results = run("table2a", tiny(methods=["rw", "pn-trpo"], seeds=[0, 1, 2]), out=out, log=None)
    assert results["counts"] == {"ran": 1, "evaluated": 0, "read back": 5, "failed": 0}
    assert (out / "table2a" / "pn-trpo-s2" / "eval.json").is_file()
    aside = out / "table2a" / "pn-trpo-s2.incomplete-1"
    assert (aside / "run.json").read_text() == "{}"  # kept as it was, never deleted
    assert mtimes(out / "table2a" / "pn-trpo-s0") == before
    assert results["methods"][1]["seeds"] == [0, 1, 2]


def test_interpreters_are_shared_across_tables_and_lavawall_evaluation_resumes(tiny_run, tmp_path):
    out = _copy(tiny_run, tmp_path)
    interpreter = (out / "interpreters" / "budgetary.pt").stat().st_mtime_ns
    results = run("fig5b", tiny(methods=["pn-trpo"], seeds=[0]), out=out, log=None)
    assert (out / "interpreters" / "budgetary.pt").stat().st_mtime_ns == interpreter  # Stage 1 not redone
    folder = out / "fig5b" / "pn-trpo-s0"
    lavawall = json.loads((folder / "eval-lavawall-by_cost_limit.json").read_text())
    assert lavawall["settings"]["kind"] == "lavawall" and set(lavawall["by_cost_limit"]) <= {"0", "2", "4"}
    assert results["jobs"][0]["summary"]["by_cost_limit"] == lavawall["by_cost_limit"]
    assert json.loads((folder / "eval.json").read_text())["settings"]["env_kwargs"]["keys"][0] == "lava0"

    # Trained but not evaluated on Lavawall (killed in between): only the evaluation runs again.
    (folder / "eval-lavawall-by_cost_limit.json").unlink()
    model = (folder / "model.zip").stat().st_mtime_ns
    results = run("fig5b", tiny(methods=["pn-trpo"], seeds=[0]), out=out, log=None)
    assert results["counts"]["evaluated"] == 1 and (folder / "model.zip").stat().st_mtime_ns == model
    assert results["jobs"][0]["summary"]["by_cost_limit"] == lavawall["by_cost_limit"]


def test_a_per_key_table_takes_its_breakdown_from_the_runs_own_evaluation(tmp_path):
    """train() evaluates on the table's episodes and groups by the kind's field, so the runner writes that evaluation
    as its per-key file instead of playing the same episodes again; it is what evaluating the saved model gives."""
    from sb3_polco.cli.training import load_model
    from sb3_polco.reproduce import execute

    options = tiny(methods=["pn-trpo"], seeds=[0])
    results = run("table2c", options, out=tmp_path, log=None)
    folder = tmp_path / "table2c" / "pn-trpo-s0"
    base = json.loads((folder / "eval.json").read_text())
    per_key = json.loads((folder / "eval-sequential-by_key.json").read_text())
    assert per_key["from"] == "eval.json" and per_key["timings"] == {"eval_s": 0.0}
    assert (per_key["overall"], per_key["by_key"]) == (base["overall"], base["by_key"])
    assert results["jobs"][0]["summary"]["by_key"] == base["by_key"]
    job = expand(get_table("table2c"), options)[1][0]
    replay, _ = execute._evaluate(load_model("trpo", folder / "model.zip", kind="sequential"), job.evaluation)
    assert (replay["overall"], replay["by_key"]) == (base["overall"], base["by_key"])

    # Any other evaluation, no per-key breakdown, or none recorded (a folder of an older train()): evaluated again.
    copy = tmp_path / "copy"
    copy.mkdir()
    recorded = base["evaluation"]
    others = [{"evaluation": {**recorded, key: value}} for key, value in [
        ("episodes", 7), ("seed", 10_001), ("n_envs", 8), ("env_kwargs", {"keys": ["agrasslava"]}),
        ("text_source", "crowd"), ("data_dir", "elsewhere"), ("kind", "budgetary"), ("group_by", "cost_limit")]]
    for change in [*others, {"by_key": None}, {"evaluation": None}]:
        changed = {k: v for k, v in {**base, **change}.items() if v is not None}
        (copy / "eval.json").write_text(json.dumps(changed))
        assert execute._own_evaluation(job, copy) is None, change
    (copy / "eval.json").write_text(json.dumps(base))
    assert execute._own_evaluation(job, copy) == per_key
    lavawall = expand(get_table("fig5b"), options)[1][0]  # trained on Budgetary, scored on Lavawall
    assert lavawall.evaluation["kind"] == "lavawall" and execute._own_evaluation(lavawall, copy) is None


DROP = object()


def _record(path, **changes):
    """Rewrite the Stage-1 settings a saved interpreter records (``DROP``: remove the key)."""
    import torch

    payload = torch.load(path, weights_only=True)
    recorded = payload["info"]["settings"]
    for key, value in changes.items():
        recorded.pop(key) if value is DROP else recorded.update({key: value})
    torch.save(payload, path)


@pytest.mark.parametrize("changes, message", [
    ({}, r"pre-trained with trajectories=4, but this invocation asks for trajectories=8"),
    # a default that changed since the file was made (here: permutations on for budgetary) is refused too
    ({"entity_permutations": True}, r"pre-trained with entity_permutations=True, but this invocation asks for "
                                    r"entity_permutations=False"),
    ({"split_seed": DROP}, r"does not record the Stage-1 setting split_seed"),
    # model sizes left to the default are recorded resolved, so a change of default_config is caught as well
    ({"config": None}, r"pre-trained with config=None, but this invocation asks for config=\{'kind': 'budgetary'"),
    # a file of another kind in its place: the kinds by name, not as <Kind.BUDGETARY: 'budgetary'>
    ({"kind": "relational"}, r"pre-trained with kind='relational', but this invocation asks for kind='budgetary';"),
])
def test_a_cached_interpreter_from_other_settings_is_refused(tiny_run, tmp_path, changes, message):
    out = _copy(tiny_run, tmp_path)
    path = out / "interpreters" / "budgetary.pt"
    _record(path, **changes)
    before = mtimes(out)
    options = tiny(methods=["pn-trpo"], seeds=[2], pretrain_trajectories=8 if not changes else 4)
    with pytest.raises(ValueError, match=message):
        run("table2a", options, out=out, log=None)
    assert mtimes(out) == before  # refused before anything is written


@pytest.mark.parametrize(("content", "problem"), [
    ("[1, 2]", "a JSON array, not an object"),
    ('{"settings": 5}', "its settings are a JSON number, not an object"),
    ('"done"', "a JSON string, not an object"),
])
def test_a_damaged_record_of_a_finished_run_is_named(tiny_run, tmp_path, capsys, content, problem):
    out = _copy(tiny_run, tmp_path)
    record = out / "table2a" / "rw-s0" / "eval.json"
    record.write_text(content)
    before = mtimes(out)
    assert main(["table2a", "--methods", "rw", "--seeds", "0", "--text-source", "synthetic", "--eval-episodes", "8",
                 "--out", str(out)]) == 2
    assert capsys.readouterr().err == (f"polco reproduce: error: {record}: not a run record of `polco reproduce` "
                                       f"({problem}); move its folder away to redo the run\n")
    assert mtimes(out) == before


def test_an_unknown_text_encoder_is_named(tmp_path):
    with pytest.raises(ValueError, match="pretrain_text_encoder='bert'; expected one of default, minilm"):
        run("table2a", tiny(pretrain_text_encoder="bert"), out=tmp_path, log=None)
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize("members", [0, -1, True, 1.5])
def test_a_bad_member_count_is_named(members, tmp_path):
    with pytest.raises(ValueError, match=f"pretrain_members={members!r}; expected a positive integer"):
        run("table2a", tiny(pretrain_members=members), out=tmp_path, log=None)
    assert not any(tmp_path.iterdir())


def test_pretrain_members_pretrains_an_ensemble_and_a_cached_file_must_match(tiny_run, tmp_path, capsys):
    import torch

    # the tiny run's one-model interpreter is not the ensemble asked for: refused, nothing written
    out = _copy(tiny_run, tmp_path)
    before = mtimes(out)
    argv = ["table2a", "--methods", "pn-trpo", "--seeds", "0", "--timesteps", "32", "--n-envs", "4", "--n-steps", "8",
            "--eval-episodes", "8", "--text-source", "synthetic", "--pretrain-trajectories", "4", "--pretrain-epochs",
            "1", "--pretrain-members", "2"]
    with pytest.raises(ValueError, match=r"holds 1 model\(s\), but this invocation asks for --pretrain-members 2"):
        run("table2a", tiny(methods=["pn-trpo"], seeds=[2], pretrain_members=2), out=out, log=None)
    assert mtimes(out) == before
    # another OUT, from the command line: Stage 1 joins two models (seeds 0 and 1), the runs use the ensemble
    fresh = tmp_path / "ensemble"
    assert main([*argv, "--out", str(fresh)]) == 0
    payload = torch.load(fresh / "interpreters" / "budgetary.pt", weights_only=True)
    assert payload["config"]["members"] == 2
    assert [m["settings"]["seed"] for m in payload["info"]["members"]] == [0, 1]
    from sb3_polco import TRPO

    assert TRPO.load(fresh / "table2a" / "pn-trpo-s0" / "model.zip").policy.interpreter.config.members == 2
    assert "2-member ensemble" in (fresh / "table2a" / "results.md").read_text()
    assert "ensemble" not in (tiny_run[0] / "table2a" / "results.md").read_text()
    # a second invocation with a new seed takes the cached ensemble as matching; one asking for one model is refused
    interpreter = (fresh / "interpreters" / "budgetary.pt").stat().st_mtime_ns
    assert main([*argv, "--seeds", "0", "1", "--out", str(fresh)]) == 0
    results = json.loads((fresh / "table2a" / "results.json").read_text())
    assert results["counts"] == {"ran": 1, "evaluated": 0, "read back": 1, "failed": 0}
    assert (fresh / "interpreters" / "budgetary.pt").stat().st_mtime_ns == interpreter
    capsys.readouterr()
    before = mtimes(fresh)
    assert main([*argv[:-1], "1", "--seeds", "2", "--out", str(fresh)]) == 2
    assert "holds 2 model(s), but this invocation asks for --pretrain-members 1" in capsys.readouterr().err
    assert mtimes(fresh) == before


def test_pretrain_members_on_the_command_line_and_in_the_dry_run(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["table2a", "--pretrain-members", "0", "--out", str(tmp_path / "out")])
    assert "--pretrain-members" in capsys.readouterr().err and not (tmp_path / "out").exists()
    assert main(["table2c", "--pretrain-members", "3", "--text-source", "synthetic", "--dry-run",
                 "--out", str(tmp_path / "out")]) == 0
    assert "Stage 1 (sequential interpreter, 3-member ensemble): pre-train" in capsys.readouterr().out


def _ensemble_of(tmp_path, tiny_run, reports=True, named_texts=True, **member_changes):
    """A copy of the tiny run whose budgetary interpreter claims to be a 2-member ensemble of its model: member 1
    recorded with seed 1 and ``member_changes`` (``reports=False``: no member reports at all; ``named_texts=False``:
    the texts named by member 0's report only, as ensembles pre-trained before the report named them)."""
    import torch

    out = _copy(tiny_run, tmp_path)
    path = out / "interpreters" / "budgetary.pt"
    payload = torch.load(path, weights_only=True)
    settings = {**payload["info"]["settings"], "split_seed": 0}
    members = [{"settings": settings, "text_source": payload["info"]["text_source"]},
               {"settings": {**settings, "seed": 1, **member_changes}}]
    payload["config"]["members"] = 2
    payload["info"] = {**payload["info"], "settings": settings, "members": members if reports else []}
    if not named_texts:
        del payload["info"]["text_source"]
    torch.save(payload, path)
    return out


@pytest.mark.parametrize("changes, message", [
    ({}, None),
    ({"named_texts": False}, None),
    ({"seed": 7}, r"budgetary.pt \(member 1\) was pre-trained with seed=7, but this invocation asks for seed=1"),
    ({"epochs": 9}, r"\(member 1\) was pre-trained with epochs=9, but this invocation asks for epochs=1"),
    ({"reports": False}, r"holds 2 models but records 0 member reports"),
])
def test_every_member_of_a_cached_ensemble_is_compared(tiny_run, tmp_path, changes, message):
    out = _ensemble_of(tmp_path, tiny_run, **changes)
    options = tiny(methods=["pn-trpo"], seeds=[2], pretrain_members=2)
    if message is None:  # member k with seed k, the split seed written out: the ensemble asked for
        planned = plan("table2a", options, out=out)
        assert [p.kind for p in planned.cached] == ["budgetary"] and not planned.pretrain
        return
    before = mtimes(out)
    with pytest.raises(ValueError, match=message):
        run("table2a", options, out=out, log=None)
    assert mtimes(out) == before


def test_a_file_from_before_a_setting_existed_reads_as_trained_without_it(tiny_run, tmp_path):
    # mask_self_triggers came after files that record no such setting; they were trained without it
    out = _copy(tiny_run, tmp_path)
    _record(out / "interpreters" / "budgetary.pt", mask_self_triggers=DROP)
    assert plan("table2a", tiny(methods=["pn-trpo"], seeds=[2]), out=out).cached
    _record(out / "interpreters" / "budgetary.pt", mask_self_triggers=True)
    with pytest.raises(ValueError, match="pre-trained with mask_self_triggers=True, but this invocation asks for "
                                         "mask_self_triggers=False"):
        plan("table2a", tiny(methods=["pn-trpo"], seeds=[2]), out=out)


def test_a_single_model_with_its_split_seed_written_out_is_the_one_asked_for(tiny_run, tmp_path):
    out = _copy(tiny_run, tmp_path)
    _record(out / "interpreters" / "budgetary.pt", split_seed=0)  # polco pretrain --seed 0 --split-seed 0
    assert plan("table2a", tiny(methods=["pn-trpo"], seeds=[2]), out=out).cached
    _record(out / "interpreters" / "budgetary.pt", split_seed=1)
    with pytest.raises(ValueError, match="pre-trained with split_seed=1, but this invocation asks for split_seed=0"):
        plan("table2a", tiny(methods=["pn-trpo"], seeds=[2]), out=out)


@needs_lm
def test_the_minilm_text_encoder_pretrains_its_own_interpreters(tiny_run, tmp_path):
    # for a new run, a cached default-encoder interpreter is not the one asked for: refused, nothing written
    out = _copy(tiny_run, tmp_path)
    before = mtimes(out)
    with pytest.raises(ValueError, match=r"pre-trained with config=.*'text_encoder': 'default'.*but this invocation "
                                         r"asks for config=.*'text_encoder': 'minilm'"):
        run("table2a", tiny(methods=["pn-trpo"], seeds=[2], pretrain_text_encoder="minilm"), out=out, log=None)
    assert mtimes(out) == before
    # another OUT: Stage 1 with the sentence model, the runs trained on it, the report says which encoder
    fresh = tmp_path / "minilm"
    run("table2a", tiny(methods=["pn-trpo"], seeds=[0], pretrain_text_encoder="minilm"), out=fresh, log=None)
    import torch

    payload = torch.load(fresh / "interpreters" / "budgetary.pt", weights_only=True)
    assert payload["config"]["text_encoder"] == "minilm"
    assert "text encoder minilm" in (fresh / "table2a" / "results.md").read_text()
    assert "text encoder" not in (tiny_run[0] / "table2a" / "results.md").read_text()
    # and a second invocation takes the cached file as matching
    results = run("table2a", tiny(methods=["pn-trpo"], seeds=[0], pretrain_text_encoder="minilm"), out=fresh,
                  log=None)
    assert results["counts"] == {"ran": 0, "evaluated": 0, "read back": 1, "failed": 0}


def test_worker_processes_give_the_same_results(tiny_run, tmp_path):
    results = run("table2a", tiny(methods=["rw", "oracle"], seeds=[0]), out=tmp_path, workers=2, log=None)
    assert results["counts"]["ran"] == 2 and "2 worker processes (spawn)" in results["backend"]
    local = next(j for j in tiny_run[1]["jobs"] if j["name"] == "rw-s0")
    assert results["jobs"][0]["summary"] == local["summary"]


def test_interpreter_table_runs(tmp_path):
    results = run("fig4a", tiny(seeds=[0], eval_episodes=3), out=tmp_path, log=None)
    assert [m["name"] for m in results["methods"]] == ["POLCO interpreter", "rule-based"]
    for method in results["methods"]:
        assert list(method["groups"]) == ["budgetary", "relational", "sequential"]
        assert set(method["groups"]["budgetary"]) == {"acc", "auc", "mse"}
    assert method["groups"]["relational"]["acc"]["values"][0] == pytest.approx(
        results["jobs"][1]["summary"]["by_kind"]["relational"]["acc"])
    assert "| ACC ↑ kind=budgetary | AUC ↑ kind=budgetary | MSE ↓ kind=budgetary |" in (
        tmp_path / "fig4a" / "results.md").read_text()


# --------------------------------------------------------------------------- Ray
@pytest.fixture(scope="module")
def ray_local():
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=1, include_dashboard=False)
    yield ray
    ray.shutdown()


def test_ray_backend_writes_the_same_files(ray_local, tiny_run, tmp_path):
    out = tmp_path / "ray"
    shutil.copytree(tiny_run[0] / "interpreters", out / "interpreters")  # shipped to the task as an input
    results = run("table2a", tiny(methods=["pn-trpo"], seeds=[0]), out=out, ray_address="local", log=None)
    local = json.loads((tiny_run[0] / "table2a" / "results.json").read_text())
    assert results["backend"].startswith("Ray") and results["counts"]["ran"] == 1
    assert set(results) == set(local) and set(results["jobs"][0]) == set(local["jobs"][1])
    assert set(results["methods"][0]) == set(local["methods"][1])
    ray_folder, local_folder = out / "table2a" / "pn-trpo-s0", tiny_run[0] / "table2a" / "pn-trpo-s0"
    assert {p.name for p in ray_folder.iterdir()} == {p.name for p in local_folder.iterdir()}
    # Same seed, one thread, same interpreter: the same run, wherever it ran.
    assert results["jobs"][0]["summary"] == local["jobs"][1]["summary"]
    assert results["jobs"][0]["settings"] == local["jobs"][1]["settings"]
    assert sorted(p.name for p in (out / "table2a").iterdir()) == ["pn-trpo-s0", "results.json", "results.md"]
