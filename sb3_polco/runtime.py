"""How torch runs on the CPU: thread count and OpenMP wait policy, chosen by the project rather than left to the user;
and which CPU that is, for the records of runs (:func:`cpu_description`).

Measured on the standard 2-core machine (docs/BENCHMARKS.md, "Threads"): with OpenMP's default *active* wait,
a thread that reaches a barrier spins on its core for a while, so when another process holds one of the cores every
parallel region of a training run waits for a descheduled thread, and throughput collapsed about 6x. A *passive* wait
(the thread sleeps at once) keeps the run going beside other work. The policy must be in the environment before
torch's OpenMP runtime starts, i.e. before ``import torch``: :func:`prepare_openmp` runs when ``sb3_polco`` is
imported, and never overrides a value the user set.
"""

from __future__ import annotations

import os
import sys

#: OpenMP wait policy the project uses unless the environment already sets one.
WAIT_POLICY = "PASSIVE"


def prepare_openmp() -> bool:
    """Set ``OMP_WAIT_POLICY`` (if unset) while torch is not imported yet; return whether the policy applies."""
    if "torch" in sys.modules:
        return os.environ.get("OMP_WAIT_POLICY", "").upper() == WAIT_POLICY
    os.environ.setdefault("OMP_WAIT_POLICY", WAIT_POLICY)
    return True


def cpu_description(cpuinfo: str | None = None) -> str:
    """The CPU as ``/proc/cpuinfo`` names it, with its family and model: two VMs that both say "AMD EPYC" can hold
    CPUs of different generations, which train at about twice the speed of each other (docs/BENCHMARKS.md), so a
    timing needs the family beside the name. Elsewhere (no ``/proc/cpuinfo``): ``platform.processor()``, else the
    architecture.

    :param cpuinfo: the text of ``/proc/cpuinfo`` (``None``: read it)
    """
    import platform

    if cpuinfo is None:
        try:
            with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as file:
                cpuinfo = file.read()
        except OSError:
            cpuinfo = ""
    fields: dict[str, str] = {}
    for line in cpuinfo.splitlines():
        if not line.strip():
            if fields:
                break  # the first processor's block is enough: a VM's cores are alike
            continue
        key, _, value = line.partition(":")
        fields[key.strip()] = value.strip()
    name = fields.get("model name") or platform.processor() or platform.machine()
    detail = [f"{label} {fields[key]}" for key, label in (("cpu family", "family"), ("model", "model")) if key in fields]
    return f"{name} ({', '.join(detail)})" if detail else name


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity, else the machine's count)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def default_threads(workers: int = 1) -> int:
    """Torch intra-op threads for one of ``workers`` training runs sharing this machine: the cores are split between
    the runs, and each run's update uses two threads of its own (the critic fit beside the policy step, see
    ``CostTRPO.train``), so a run gets half of its share. On the 2-core machine: 1."""
    return max(1, available_cores() // max(1, workers) // 2)


def configure_torch(threads: int | None = None, workers: int = 1) -> int:
    """Prepare OpenMP, then set torch's intra-op threads: ``threads``, else ``$OMP_NUM_THREADS``, else
    :func:`default_threads`. Returns the thread count set."""
    prepare_openmp()
    import torch

    if threads is None:
        env_threads = os.environ.get("OMP_NUM_THREADS", "")
        threads = int(env_threads) if env_threads.isdigit() and int(env_threads) > 0 else default_threads(workers)
    torch.set_num_threads(threads)
    return threads
