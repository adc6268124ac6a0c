"""``polco reproduce TABLE``: a table × seeds, run to the end, resumed where it stopped.

1. Expand the table into Stage-1 pre-trainings and jobs (:mod:`.jobs`) and check everything before anything
   runs: options, the contents of ``OUT``, the settings of finished runs, cached interpreters, the texts.
2. Stage 1: pre-train one interpreter per kind (seed 0; an ensemble: seeds 0 .. K-1) into
   ``OUT/interpreters/<kind>.pt``, unless it is there; every run of that kind, in every table of ``OUT``, uses it.
3. Run the jobs, ``--workers`` at a time in local processes or as Ray tasks; a finished job folder is read
   back, a half-finished one is moved aside and redone.
4. Write ``OUT/<table>/results.json`` and ``results.md`` after every job, so they always show what is done.
"""

from __future__ import annotations

import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from sb3_polco.reproduce import folders
from sb3_polco.reproduce.execute import machine_info
from sb3_polco.reproduce.jobs import Job, Options, Pretraining, expand
from sb3_polco.reproduce.report import aggregate, job_record, write_results
from sb3_polco.reproduce.tables import Table, get_table

DEFAULT_OUT = "runs/reproduce"
STATUS = {folders.NEW: "ran", folders.INCOMPLETE: "ran", folders.EVALUATE: "evaluated", folders.DONE: "read back"}


class JobsFailed(RuntimeError):
    """Some jobs failed; the others finished and the results files show them."""


@dataclass
class Plan:
    """What an invocation will do, decided before anything runs."""

    table: Table
    options: Options
    out: Path
    jobs: list[Job]
    states: dict[str, str]
    pretrain: list[Pretraining]
    cached: list[Pretraining] = field(default_factory=list)

    def describe(self) -> str:
        lines = [f"{self.table.name} ({self.table.paper}) in {self.out / self.table.name}:"]
        lines += [f"  {p.label}: {'cached' if p in self.cached else 'pre-train'} -> {p.path}"
                  for p in (*self.cached, *self.pretrain)]
        what = {folders.NEW: "run", folders.INCOMPLETE: "move the half-finished folder aside, run",
                folders.EVALUATE: "take the table's breakdown from eval.json, or evaluate the saved model",
                folders.DONE: "read back"}
        for job in self.jobs:
            m = job.method
            how = m.agent or m.interpreter or f"{m.policy}+{m.algo}" + (" (ground truth)" if m.ground_truth else "")
            extra = f" {job.method.policy_kwargs}" if m.policy_kwargs else ""
            lines.append(f"  {job.folder:<40} {m.name} [{how}{extra}]: {what[self.states[job.name]]}")
        return "\n".join(lines)


def plan(table_name: str, options: Options, out: str | Path = DEFAULT_OUT) -> Plan:
    """Check everything and decide what to run; raises ``ValueError``/``FileNotFoundError`` naming the problem."""
    table = get_table(table_name)
    pretrainings, jobs = expand(table, options)
    out = Path(out).resolve()  # the runs execute inside OUT
    folders.check_contents(out, table)
    states = {job.name: folders.job_state(out, job) for job in jobs}
    for job in jobs:
        if states[job.name] in (folders.DONE, folders.EVALUATE):
            folders.check_recorded(out, job)
    # Stage 1 only for the kinds a job still has to read (a trained model holds its interpreter).
    needed = {path for job in jobs if states[job.name] in (folders.NEW, folders.INCOMPLETE) for path in job.interpreters}
    pretrainings = [p for p in pretrainings if p.path in needed]
    cached = [p for p in pretrainings if (out / p.path).exists()]
    for pretraining in cached:
        folders.check_interpreter(out, pretraining)
    _check_texts(table, options)
    return Plan(table, options, out, jobs, states, [p for p in pretrainings if p not in cached], cached)


def _check_texts(table: Table, options: Options) -> None:
    """Read the text files every run will read, so a missing or broken data folder fails now."""
    from sb3_polco.envs.registration import kind_of
    from sb3_polco.text import make_text_source

    kinds = set(table.kinds) or {kind_of(table.env), table.eval_kind or kind_of(table.env)}
    for kind in sorted(kinds):
        for split in ("train", "test"):
            make_text_source(kind, split, data_dir=options.data_dir, source=options.text_source)


def run(table_name: str, options: Options | None = None, out: str | Path = DEFAULT_OUT, workers: int = 1,
        ray_address: str | None = None, dry_run: bool = False, log=print) -> dict | None:
    """Run (or resume) one table.

    :param table_name: a name of :data:`~sb3_polco.reproduce.tables.TABLES`
    :param options: seeds, budgets, texts, methods (:class:`~sb3_polco.reproduce.jobs.Options`)
    :param out: the results root ``OUT``
    :param workers: jobs at once on this machine (a "local" Ray instance: its CPUs)
    :param ray_address: run the jobs as Ray tasks on this cluster ("local" starts one here)
    :param dry_run: print what would run and stop
    :param log: where progress lines go (``None``: silent)
    :return: the results (as written to results.json), or ``None`` for a dry run
    :raises JobsFailed: after writing the results of the jobs that finished
    """
    from sb3_polco.reproduce.local_backend import LocalBackend
    from sb3_polco.reproduce.ray_backend import RayBackend

    log = log or (lambda *_: None)
    options = options or Options()
    backend = RayBackend(ray_address, workers) if ray_address else LocalBackend(workers)
    the_plan = plan(table_name, options, out)
    backend.check()
    if dry_run:
        log(the_plan.describe())
        return None
    with folders.lock(the_plan.out):
        # Decide again under the lock: another invocation may have finished jobs since the check above.
        return _execute(plan(table_name, options, out), backend, log)


def _execute(p: Plan, backend, log) -> dict:
    start = time.perf_counter()
    out, table = p.out, p.table
    log(f"polco reproduce {table.name}: {len(p.jobs)} jobs, {backend.description}; results in {out / table.name}")
    for job in p.jobs:
        if p.states[job.name] == folders.INCOMPLETE:
            log(f"  {job.folder} is half-finished (no eval.json): moved aside to {folders.move_aside(out, job).name}")

    failed: list[str] = []
    if p.pretrain:
        threads = backend.pretrain_threads(len(p.pretrain))
        for pretraining in p.pretrain:
            pretraining.threads = threads

        def pretrained(task: Pretraining, error: str | None) -> None:
            log(f"  {task.label}: {'FAILED' if error else 'done'}" + (f"\n{error}" if error else ""))
            if error:
                failed.append(task.label)

        log(f"  Stage 1: pre-training {', '.join(t.kind for t in p.pretrain)} (torch threads each: {threads})")
        backend.run(p.pretrain, out, pretrained)
        if failed:
            raise JobsFailed(f"Stage 1 failed ({', '.join(failed)}); no job was started")

    interpreters = _interpreters(p)
    records = {job.name: None for job in p.jobs}

    def finished(job: Job, error: str | None) -> None:
        status = "failed" if error else STATUS[p.states[job.name]]
        records[job.name] = job_record(out, job, status, error)
        done = sum(r is not None for r in records.values())
        log(f"  [{done}/{len(p.jobs)}] {job.folder}: {status}" + _brief(records[job.name]))
        if error:
            failed.append(job.folder)
            log(error)
        _write(p, backend, records, start, interpreters)

    todo = [job for job in p.jobs if p.states[job.name] != folders.DONE]
    for job in p.jobs:
        if p.states[job.name] == folders.DONE:
            records[job.name] = job_record(out, job, "read back")
    if len(todo) < len(p.jobs):
        log(f"  {len(p.jobs) - len(todo)} finished jobs read back")
    backend.run(todo, out, finished)
    results = _write(p, backend, records, start, interpreters)
    log(f"wrote {out / table.name / 'results.md'}")
    if failed:
        raise JobsFailed(f"{len(failed)} jobs failed: {', '.join(failed)}; the next invocation redoes them")
    return results


def _brief(record: dict) -> str:
    overall = record.get("summary", {}).get("overall")
    if not overall:
        return ""
    return f" (J_R {overall['J_R']:.2f}, Δ_C {overall['delta_C']:+.2f}, Δ_RC {overall['delta_RC']:.2f})"


def _write(p: Plan, backend, records: dict, start: float, interpreters: dict) -> dict:
    finished = [r for r in records.values() if r is not None]
    counts = {status: sum(r["status"] == status for r in finished) for status in ("ran", "evaluated", "read back",
                                                                                  "failed")}
    results = {
        "table": p.table.name, "paper": p.table.paper, "title": p.table.title, "notes": p.table.notes,
        "command": sys.argv, "options": asdict(p.options), "backend": backend.description, "driver": machine_info(),
        "wall_s": time.perf_counter() - start, "counts": counts, "interpreters": interpreters,
        "methods": aggregate(p.table, finished), "jobs": finished,
    }
    write_results(p.out, p.table, results)
    return results


def _interpreters(p: Plan) -> dict:
    """What results.json says about the Stage-1 interpreters the jobs use."""
    from sb3_polco.interpreter.io import payload_members, read_payload

    out = {}
    for kind in sorted({Path(path).stem for job in p.jobs for path in job.interpreters}):
        path = p.out / "interpreters" / f"{kind}.pt"
        if path.exists():
            payload = read_payload(path)
            info = payload.get("info", {})
            out[kind] = {"path": str(path.relative_to(p.out)), "settings": info.get("settings", {}),
                         "members": payload_members(payload),
                         "validation": info.get("validation"), "total_time_s": info.get("total_time_s"),
                         "text_source": info.get("text_source")}
    return out
