"""Moving a task's files to a Ray node and its results back, as in-memory ``tar.gz`` archives.

A Ray node need not share the driver's disk: a task takes the files it reads (the Stage-1 interpreter, a
finished job folder to evaluate again) in one archive, runs in a scratch folder laid out like ``OUT``, and
returns the folder (or file) it produced in another. The driver merges that into ``OUT`` without
overwriting anything, and a new job folder appears at once (one rename), so ``OUT`` never holds half of a
finished job.
"""

from __future__ import annotations

import io
import os
import platform
import shutil
import tarfile
import tempfile
from pathlib import Path

from sb3_polco.reproduce.execute import EVAL_FILE, JOB_FILE, execute_in
from sb3_polco.reproduce.folders import STAGING_PREFIX
from sb3_polco.reproduce.jobs import Job, Pretraining


def output_path(task: Job | Pretraining) -> str:
    """What ``task`` produces, relative to ``OUT``."""
    return task.path if isinstance(task, Pretraining) else task.folder


def input_paths(root: Path, task: Job | Pretraining) -> list[str]:
    """What ``task`` reads, relative to ``OUT``: its interpreters and whatever its folder already holds."""
    return [path for path in _readable(task) if (root / path).exists()]


def _readable(task: Job | Pretraining) -> list[str]:
    return [] if isinstance(task, Pretraining) else [*task.interpreters, task.folder]


def pack(root: Path, paths: list[str]) -> bytes:
    """A ``tar.gz`` of ``paths`` (relative to ``root``)."""
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode="w:gz") as archive:
        for path in paths:
            archive.add(root / path, arcname=path)
    return buffer.getvalue()


def unpack(data: bytes, root: Path, allowed: list[str]) -> None:
    """Extract an archive of :func:`pack` into ``root``; every member must lie under one of ``allowed``."""
    with tarfile.open(fileobj=io.BytesIO(data), mode="r:gz") as archive:
        for member in archive.getmembers():
            name = Path(member.name)
            inside = not name.is_absolute() and ".." not in name.parts
            if not inside or not any(name == Path(a) or Path(a) in name.parents for a in allowed):
                raise ValueError(f"archive member {member.name!r} lies outside {allowed}")
            if not (member.isfile() or member.isdir()):
                raise ValueError(f"archive member {member.name!r} is neither a file nor a folder")
        archive.extractall(root, filter="data")


def run_packed(task: Job | Pretraining, inputs: bytes) -> bytes:
    """The Ray task: run ``task`` in a scratch copy of its inputs and return what it produced."""
    data_dir = task.data_dir if isinstance(task, Pretraining) else task.settings.get("data_dir")
    if data_dir and not Path(data_dir).is_dir():
        raise FileNotFoundError(f"data folder {data_dir} not found on Ray node {platform.node()}: every node "
                                f"needs the crowd-sourced texts at the path the driver uses")
    with tempfile.TemporaryDirectory(prefix="polco-reproduce-") as scratch:
        root = Path(scratch)
        unpack(inputs, root, _readable(task))
        (root / output_path(task)).parent.mkdir(parents=True, exist_ok=True)
        execute_in(root, task)
        return pack(root, [output_path(task)])


def merge(root: Path, task: Job | Pretraining, data: bytes) -> None:
    """Put what a Ray task produced into ``OUT``; files already there are kept as they are."""
    target = root / output_path(task)
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(dir=target.parent, prefix=STAGING_PREFIX))
    try:
        unpack(data, staging, [output_path(task)])
        produced = staging / output_path(task)
        if not target.exists():
            os.replace(produced, target)  # one rename: the folder appears complete
            return
        # A folder that was evaluated again: add the new files, eval.json and job.json last (they mark an end).
        files = sorted((p for p in produced.rglob("*") if p.is_file()),
                       key=lambda p: (p.name in (EVAL_FILE, JOB_FILE), str(p)))
        for source in files:
            destination = target / source.relative_to(produced)
            if not destination.exists():
                destination.parent.mkdir(parents=True, exist_ok=True)
                os.replace(source, destination)
    finally:
        shutil.rmtree(staging, ignore_errors=True)  # the runner's own scratch, never a job folder
