"""The results folder ``OUT``: what is in it, what each job's folder says about the job, and the lock.

Layout (everything in it is written by the runner)::

    OUT/.lock                          held while an invocation runs
    OUT/interpreters/<kind>.pt         Stage 1, shared by every table of OUT
    OUT/<table>/results.json, results.md
    OUT/<table>/<slug>-s<seed>/        one job: eval.json (its end mark), job.json, ... (see execute.py)
    OUT/<table>/<slug>-s<seed>.incomplete-<n>/   a crashed or killed job, moved aside and redone

A job folder without ``eval.json`` is half-finished: it is renamed aside, never deleted.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import platform
import re
from pathlib import Path

from sb3_polco.constraints import KINDS, Kind
from sb3_polco.reproduce.execute import EVAL_FILE
from sb3_polco.reproduce.jobs import INTERPRETERS, Job, Pretraining
from sb3_polco.reproduce.tables import TABLES, Table
from sb3_polco.utils import TEMPORARY_NAME, check_output_dir

LOCK = ".lock"
RESULTS = ("results.json", "results.md")
STAGING_PREFIX = ".staging-"
_TEMP = TEMPORARY_NAME  # atomic writes in progress (utils.replace_atomically)

NEW, DONE, EVALUATE, INCOMPLETE = "new", "done", "evaluate", "incomplete"


def _foreign(path: Path, expected: str) -> ValueError:
    return ValueError(f"{path}: not written by `polco reproduce`; {expected}. Move it away or choose another --out")


def check_contents(out: Path, table: Table) -> None:
    """Raise ``ValueError`` naming the first entry of ``OUT``, ``OUT/interpreters`` or ``OUT/<table>`` that
    the runner does not write (so a mistyped ``--out`` never mixes runs into someone's folder)."""
    check_output_dir(out, "--out")  # not a file, nor below one
    if not out.exists():
        return
    for entry in sorted(out.iterdir()):
        if entry.name == LOCK or (entry.is_dir() and entry.name in (*TABLES, INTERPRETERS)):
            continue
        raise _foreign(entry, f"{out} holds only {INTERPRETERS}/, {LOCK} and one folder per table "
                              f"({', '.join(TABLES)})")
    interpreters = out / INTERPRETERS
    if interpreters.is_dir():
        for entry in sorted(interpreters.iterdir()):
            if entry.is_file() and (entry.name in {f"{kind}.pt" for kind in KINDS} or _TEMP.match(entry.name)):
                continue
            if entry.is_dir() and entry.name.startswith(STAGING_PREFIX):
                continue
            raise _foreign(entry, f"{interpreters} holds only <kind>.pt files ({', '.join(KINDS)})")
    folder = out / table.name
    if folder.is_dir():
        run = re.compile(rf"^({'|'.join(map(re.escape, table.slugs))})-s\d+(\.incomplete-\d+)?$")
        for entry in sorted(folder.iterdir()):
            if entry.is_file() and (entry.name in RESULTS or _TEMP.match(entry.name)):
                continue
            if entry.is_dir() and (run.match(entry.name) or entry.name.startswith(STAGING_PREFIX)):
                continue
            raise _foreign(entry, f"{folder} holds only {' and '.join(RESULTS)} and run folders named "
                                  f"<method>-s<seed> with method one of {', '.join(table.slugs)} (e.g. "
                                  f"{table.slugs[0]}-s0)")


def job_state(out: Path, job: Job) -> str:
    """``new`` (no folder), ``done``, ``evaluate`` (trained, the table's own evaluation missing) or
    ``incomplete`` (a folder without ``eval.json``: the job crashed or was killed)."""
    folder = out / job.folder
    if not folder.exists():
        return NEW
    if not (folder / EVAL_FILE).is_file():
        return INCOMPLETE
    if job.evaluation_file and not (folder / job.evaluation_file).is_file():
        return EVALUATE
    return DONE


def _read_json(path: Path) -> dict:
    """A run's JSON record; ``ValueError`` naming the file if it is not a JSON object with a ``settings`` object."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as error:
        raise ValueError(f"{path}: not readable as JSON ({error}); move its folder away to redo the run") from None
    # Hand-edited or written by something else: an array or a number where the runner writes an object
    if not isinstance(data, dict):
        problem = f"a JSON {_json_type(data)}, not an object"
    elif not isinstance(data.get("settings", {}), dict):
        problem = f"its settings are a JSON {_json_type(data['settings'])}, not an object"
    else:
        return data
    raise ValueError(f"{path}: not a run record of `polco reproduce` ({problem}); move its folder away to redo the run")


def _json_type(value) -> str:
    return {list: "array", str: "string", bool: "boolean", type(None): "null"}.get(type(value), "number")


def check_recorded(out: Path, job: Job) -> None:
    """A finished job is read back, never redone: raise ``ValueError`` if it ran with other settings than
    this invocation asks for (``--timesteps``, ``--eval-episodes``, texts, ...)."""
    folder = out / job.folder
    pairs = [(folder / EVAL_FILE, job.settings)]
    if job.evaluation_file and (folder / job.evaluation_file).is_file():
        pairs.append((folder / job.evaluation_file, job.evaluation))
    for path, requested in pairs:
        recorded = _read_json(path).get("settings", {})
        for key, value in requested.items():
            if recorded.get(key) != value:
                raise ValueError(
                    f"{path} was written with {key}={recorded.get(key)!r}, but this invocation asks for "
                    f"{key}={value!r}; a finished run is never redone: use the same options, another --out, or "
                    f"move {folder} away to redo it"
                )


def check_interpreter(out: Path, pretraining: Pretraining) -> None:
    """A cached ``OUT/interpreters/<kind>.pt`` must come from the Stage-1 settings asked for now.

    Every setting is compared, the per-kind defaults included (resolved as :func:`pretrain` resolves them), so
    a file pre-trained before a default changed is refused rather than silently reused. Only ``threads`` is
    left out: it changes the numerics, not what is learned. The split seed is compared as the seed of the split
    it gives (``split_seed``, else ``seed``). An ensemble must hold ``pretraining.members`` models, member ``k``
    pre-trained with seed ``k`` and otherwise the same settings.
    """
    from sb3_polco.interpreter.io import payload_members, read_payload, recorded_text_source
    from sb3_polco.interpreter.stage1 import PretrainSettings
    from sb3_polco.text import make_text_source

    path = out / pretraining.path
    payload = read_payload(path)
    info = payload.get("info", {})
    members = payload_members(payload)
    if members != pretraining.members:
        raise ValueError(f"{path} holds {members} model(s), but this invocation asks for --pretrain-members "
                         f"{pretraining.members}; use the same Stage-1 options or another --out")
    settings = PretrainSettings.from_dict(pretraining.settings).resolved()
    requested = dataclasses.replace(settings, split_seed=settings.effective_split_seed).to_dict()
    _compare_settings(path, "", info.get("settings", {}), requested)
    reports = info.get("members", []) if members > 1 else []
    if members > 1 and len(reports) != members:
        raise ValueError(f"{path} holds {members} models but records {len(reports)} member reports; use another "
                         f"--out, or move the file away to pre-train it again")
    for k, report in enumerate(reports):
        _compare_settings(path, f" (member {k})", report.get("settings", {}), {**requested, "seed": requested["seed"] + k})
    source = type(make_text_source(pretraining.kind, "train", data_dir=pretraining.data_dir,
                                   source=pretraining.text_source)).__name__
    recorded_source = recorded_text_source(info)
    if recorded_source != source:
        raise ValueError(f"{path} was pre-trained on {recorded_source} texts, but this invocation uses "
                         f"{source}; use the same texts or another --out")


def _compare_settings(path: Path, which: str, recorded: dict, requested: dict) -> None:
    """Raise unless ``recorded`` (a file's settings, as written) holds every requested setting but ``threads``,
    read through ``PretrainSettings.recorded`` (a ``split_seed`` of ``None`` is the split of its ``seed``, a setting
    newer than the file the value it was trained with; any other missing key is named)."""
    from sb3_polco.interpreter.stage1 import PretrainSettings

    recorded = PretrainSettings.recorded(recorded)
    for key, value in requested.items():
        if key == "threads":
            continue
        if key not in recorded:
            raise ValueError(f"{path}{which} does not record the Stage-1 setting {key} (pre-trained by an older "
                             f"sb3_polco?); this invocation asks for {key}={value!r}; use another --out, or move "
                             f"the file away to pre-train it again")
        if recorded[key] != value:
            raise ValueError(f"{path}{which} was pre-trained with {key}={_shown(recorded[key])!r}, but this invocation "
                             f"asks for {key}={_shown(value)!r}; use the same Stage-1 options or another --out")


def _shown(value):
    """``value`` as the message shows it: a :class:`~sb3_polco.constraints.Kind` by its name, not the enum's repr."""
    return value.value if isinstance(value, Kind) else value


def move_aside(out: Path, job: Job) -> Path:
    """Rename a half-finished job folder to ``<name>.incomplete-<n>`` (the first free n) and return it."""
    folder = out / job.folder
    n = 1
    while (aside := folder.with_name(f"{folder.name}.incomplete-{n}")).exists():
        n += 1
    folder.rename(aside)
    return aside


def _alive(pid) -> bool:
    try:
        os.kill(int(pid), 0)
    except (ProcessLookupError, ValueError, TypeError):
        return False
    except PermissionError:
        return True
    return True


def _holder(path: Path) -> dict | None:
    """The ``{"host", "pid"}`` a lock file records, or ``None`` if it records no such thing (an empty or damaged
    file, or one an invocation opened a moment ago and has not yet written)."""
    try:
        holder = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return holder if isinstance(holder, dict) and {"host", "pid"} <= holder.keys() else None


@contextlib.contextmanager
def lock(out: Path):
    """Hold ``OUT/.lock`` while running: two invocations on one folder would redo each other's jobs.

    A lock left by a dead process of this host is taken over; one from another host must be removed by hand.
    """
    out.mkdir(parents=True, exist_ok=True)
    path = out / LOCK
    me = {"host": platform.node(), "pid": os.getpid()}
    for _ in range(2):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            break
        except FileExistsError:
            holder = _holder(path)
            if holder is None:
                raise FileExistsError(f"{path} is empty or damaged (no pid and host of a `polco reproduce`): if no "
                                      f"other `polco reproduce` uses {out}, delete {path} and run again") from None
            if holder["host"] == me["host"] and not _alive(holder["pid"]):
                path.unlink(missing_ok=True)  # its process is gone
                continue
            raise FileExistsError(f"{out} is in use by another `polco reproduce` (pid {holder.get('pid')} on "
                                  f"{holder.get('host')}); wait for it, or delete {path} if it is gone") from None
    else:
        raise FileExistsError(f"could not take {path}")
    with os.fdopen(fd, "w") as handle:
        json.dump(me, handle)
    try:
        yield
    finally:
        path.unlink(missing_ok=True)
