"""Run tasks as Ray remote tasks, one CPU each: ``polco reproduce TABLE --ray-address ADDR``.

``ADDR`` is what ``ray.init(address=...)`` takes ("auto" for the cluster this machine belongs to,
"ray://host:10001" for a Ray client), or "local" to start a Ray instance on this machine with ``--workers``
CPUs. Each task ships its inputs and results as archives (:mod:`.transport`), so the nodes need
``sb3_polco`` importable and the data folder at the driver's path, but not the driver's disk; every file of
``OUT`` is written by the driver, with the same resume rule as the local backend.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from sb3_polco.reproduce.transport import input_paths, merge, pack, run_packed

RAY_MISSING = "the Ray backend (--ray-address) needs the `ray` package: pip install 'sb3_polco[ray]'"


def import_ray():
    """``ray``, or ``ImportError`` naming the extra to install."""
    try:
        import ray
    except ImportError as error:
        raise ImportError(RAY_MISSING) from error
    return ray


class RayBackend:
    """Tasks as Ray remote tasks.

    :param address: "local", "auto", "ray://host:port", or a cluster address
    :param workers: CPUs of a "local" instance
    """

    def __init__(self, address: str, workers: int = 1):
        if not isinstance(address, str) or not address:
            raise ValueError(f"ray_address={address!r}; expected 'local', 'auto' or a Ray address like ray://host:10001")
        self.address = address
        self.workers = workers

    @property
    def description(self) -> str:
        return f"Ray ({self.address}), 1 CPU per job"

    def check(self) -> None:
        """Fail before anything runs when Ray is not installed."""
        import_ray()

    def pretrain_threads(self, n_tasks: int) -> int:
        return 1  # a task holds one CPU

    def run(self, tasks: list, root: Path, on_done: Callable[[object, str | None], None]) -> None:
        """Submit ``tasks`` and merge each result into ``root`` as it arrives; ``on_done(task, error)``."""
        if not tasks:
            return
        ray = import_ray()
        started = not ray.is_initialized()
        if started:  # an instance this process already joined (a test, a notebook) is used as it is
            if self.address == "local":
                ray.init(num_cpus=self.workers, include_dashboard=False)
            else:
                ray.init(address=self.address)
        try:
            remote = ray.remote(num_cpus=1, max_retries=0)(run_packed)
            pending = {remote.remote(task, pack(root, input_paths(root, task))): task for task in tasks}
            while pending:
                (ready,), _ = ray.wait(list(pending), num_returns=1)
                task = pending.pop(ready)
                try:
                    merge(root, task, ray.get(ready))
                except Exception as error:  # ray.exceptions.RayTaskError carries the remote traceback
                    on_done(task, str(error))
                    continue
                on_done(task, None)
        finally:
            if started:
                ray.shutdown()
