"""Run one Stage-1 pre-training or one job, with paths relative to the results root ``OUT``.

Every backend calls :func:`execute_in`: the local processes in ``OUT`` itself, a Ray task in a scratch copy
of the files the task reads (:mod:`.transport`). What a job does depends only on what its folder holds, so
nothing finished is ever redone or overwritten:

- no ``eval.json``: train the row (``training.train``), or evaluate the built-in agent, or score the
  interpreters; each writes ``eval.json`` last;
- a trained row whose table needs another breakdown (Lavawall, per d, per key) and lacks its
  ``eval-<kind>-by_<group>.json``: take it from ``eval.json`` where that is the same evaluation (``train()``
  groups by the kind's field, on the same episodes), else evaluate the saved model;
- no ``job.json``: write where and how long it ran.
"""

from __future__ import annotations

import contextlib
import json
import os
import platform
import time
from pathlib import Path

from sb3_polco.reproduce.jobs import Job, Pretraining, interpreter_path
from sb3_polco.runtime import cpu_description
from sb3_polco.utils import atomic_write_bytes

EVAL_FILE = "eval.json"
JOB_FILE = "job.json"


def machine_info() -> dict:
    """Where this process runs (hostname, OS, processor, the CPU by name, family and model, cores)."""
    return {"host": platform.node(), "platform": platform.platform(),
            "processor": platform.processor() or platform.machine(), "cpu": cpu_description(),
            "cpu_count": os.cpu_count(), "python": platform.python_version()}


def write_json(path: Path, data: dict) -> None:
    atomic_write_bytes(path, (json.dumps(data, indent=2, default=str) + "\n").encode())


@contextlib.contextmanager
def working_directory(path):
    old = os.getcwd()
    os.chdir(path)
    try:
        yield
    finally:
        os.chdir(old)


def execute_in(root, task: Job | Pretraining) -> None:
    """Run ``task`` with ``root`` as working directory and one torch thread (both restored afterwards)."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(task.threads if isinstance(task, Pretraining) else 1)
    try:
        with working_directory(root):
            execute(task)
    finally:
        torch.set_num_threads(threads)


def execute(task: Job | Pretraining) -> None:
    """Run ``task`` in the working directory (see the module docstring for what a job does)."""
    if isinstance(task, Pretraining):
        _pretrain(task)
    else:
        _run_job(task)


def _pretrain(task: Pretraining) -> None:
    from sb3_polco.interpreter.io import save_interpreter
    from sb3_polco.interpreter.stage1 import PretrainSettings, pretrain_members

    if Path(task.path).exists():
        return
    settings = PretrainSettings.from_dict({**task.settings, "threads": task.threads})
    model, report = pretrain_members(settings, task.members, data_dir=task.data_dir, text_source=task.text_source,
                                     progress=False, log=None)
    report["machine"] = machine_info()
    save_interpreter(model, task.path, info=report)


def _run_job(job: Job) -> None:
    folder = Path(job.folder)
    start = time.perf_counter()
    if not (folder / EVAL_FILE).exists():
        if job.method.job_type == "train":
            from sb3_polco.cli.training import TrainSettings, train

            train(TrainSettings(**job.settings), progress=False, log=lambda message: None)
        elif job.method.job_type == "evaluate":
            _evaluate_agent(job, folder)
        else:
            _score_interpreters(job, folder)
    if job.evaluation_file and not (folder / job.evaluation_file).exists():
        own = _own_evaluation(job, folder)
        if own is not None:
            write_json(folder / job.evaluation_file, own)
        else:
            _evaluate_model(job, folder)
    if not (folder / JOB_FILE).exists():
        write_json(folder / JOB_FILE, {"table": job.table, "method": job.method.name, "seed": job.seed,
                                       "wall_s": time.perf_counter() - start, "machine": machine_info()})


def _evaluate(agent, evaluation: dict) -> tuple[dict, float]:
    from sb3_polco.evaluation import evaluate_vec, summarize

    start = time.perf_counter()
    results = evaluate_vec(agent, evaluation["kind"], evaluation["episodes"], seed=evaluation["seed"],
                           split=evaluation["split"], data_dir=evaluation["data_dir"],
                           text_source=evaluation["text_source"], **evaluation["env_kwargs"])
    return summarize(results, group_by=evaluation["group_by"]), time.perf_counter() - start


def _evaluate_agent(job: Job, folder: Path) -> None:
    evaluation = {k: v for k, v in job.settings.items() if k != "agent"}
    summary, seconds = _evaluate(job.settings["agent"], evaluation)
    summary.update({"settings": job.settings, "timings": {"eval_s": seconds}})
    folder.mkdir(parents=True, exist_ok=True)
    write_json(folder / EVAL_FILE, summary)


def _own_evaluation(job: Job, folder: Path) -> dict | None:
    """``train()``'s evaluation in ``eval.json`` as the job's ``evaluation_file``, where it records being that
    evaluation (env kind, breakdown, episodes, env seed, batch, texts, env arguments); ``None`` where it is not, or
    records nothing: a run folder written before ``train()`` recorded it may hold other groups, or episodes that
    an evaluation of its model no longer gives (actions drawn before they were seeded, a minilm text encoded in a
    batch or with the interpreter's dropout on)."""
    from sb3_polco.evaluation import EVAL_N_ENVS

    base = json.loads((folder / EVAL_FILE).read_text())
    group = f"by_{job.evaluation['group_by']}"
    if base.get("evaluation") != {**job.evaluation, "n_envs": EVAL_N_ENVS} or group not in base:
        return None
    # no time of its own: the episodes were played once, by train()
    return {"overall": base["overall"], group: base[group], "settings": job.evaluation,
            "timings": {"eval_s": 0.0}, "from": EVAL_FILE}


def _evaluate_model(job: Job, folder: Path) -> None:
    from sb3_polco.cli.training import load_model

    model = load_model(job.settings["algo"], folder / "model.zip", kind=job.evaluation["kind"])
    summary, seconds = _evaluate(model, job.evaluation)
    summary.update({"settings": job.evaluation, "timings": {"eval_s": seconds}})
    write_json(folder / job.evaluation_file, summary)


def _score_interpreters(job: Job, folder: Path) -> None:
    from sb3_polco.interpreter.evaluation import evaluate_interpreter
    from sb3_polco.interpreter.io import load_interpreter
    from sb3_polco.interpreter.rule_based import RuleBasedInterpreter
    from sb3_polco.text import make_text_source

    s = job.settings
    start = time.perf_counter()
    by_kind = {}
    for kind in s["kinds"]:
        if s["model"] == "rule":
            model = RuleBasedInterpreter().fit(make_text_source(kind, "train", data_dir=s["data_dir"],
                                                                source=s["text_source"]))
        else:
            model = load_interpreter(interpreter_path(kind), kind=kind)
        source = make_text_source(kind, s["split"], data_dir=s["data_dir"], source=s["text_source"])
        by_kind[kind] = evaluate_interpreter(model, kind, source, n_maps=s["maps"], rollout_length=s["rollout_length"],
                                             seed=s["seed"])
    folder.mkdir(parents=True, exist_ok=True)
    write_json(folder / EVAL_FILE, {"by_kind": by_kind, "settings": s,
                                    "timings": {"eval_s": time.perf_counter() - start}})
