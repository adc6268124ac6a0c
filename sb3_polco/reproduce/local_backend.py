"""Run tasks on this machine: one after another in this process, or ``workers`` spawned processes at once.

Spawned (not forked) workers start clean of the driver's torch threads and state; each runs one task at a
time with one torch thread, so ``workers`` tasks use about ``workers`` cores.
"""

from __future__ import annotations

import os
import traceback
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path

from sb3_polco.reproduce.execute import execute_in


def _guarded(root: Path, task) -> str | None:
    """Run ``task``; its traceback as text if it failed (a worker's exception may not pickle)."""
    try:
        execute_in(root, task)
    except Exception:
        return traceback.format_exc()
    return None


class LocalBackend:
    """Tasks as local processes.

    :param workers: tasks at once; 1 runs them in this process
    """

    def __init__(self, workers: int = 1):
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ValueError(f"workers={workers!r}; expected a positive integer")
        self.workers = workers

    @property
    def description(self) -> str:
        if self.workers == 1:
            return "local, 1 job at a time in the driver process"
        return f"local, {self.workers} worker processes (spawn), 1 torch thread each"

    def check(self) -> None:
        """Nothing to check for local processes."""

    def pretrain_threads(self, n_tasks: int) -> int:
        """Torch threads of each Stage-1 pre-training when ``n_tasks`` of them run: the ``workers`` cores the
        user gave are shared among them (at most 4 threads each, pre-training's own default)."""
        return max(1, min(4, os.cpu_count() or 1, self.workers // max(1, min(self.workers, n_tasks))))

    def run(self, tasks: list, root: Path, on_done: Callable[[object, str | None], None]) -> None:
        """Run ``tasks`` in ``root``; ``on_done(task, error)`` in this process after each (``error``: the
        traceback text of a failed task, else ``None``)."""
        if self.workers == 1 or len(tasks) <= 1:
            for task in tasks:
                on_done(task, _guarded(root, task))
            return
        with ProcessPoolExecutor(min(self.workers, len(tasks)), mp_context=get_context("spawn")) as pool:
            futures = {pool.submit(_guarded, root, task): task for task in tasks}
            for future in as_completed(futures):
                try:
                    error = future.result()
                except Exception:  # the worker process died (killed, out of memory)
                    error = traceback.format_exc()
                on_done(futures[future], error)
