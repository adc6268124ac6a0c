"""End-to-end training throughput: env steps per second of POLCO, PN w/ TRPO and CF w/ PCPO at ``polco train``'s
defaults, alone and beside a busy process, with MiniGrid's single-env steps/s from the same run as the yardstick.

Each measurement runs in a fresh process that sets up torch exactly as ``polco train`` does
(:func:`sb3_polco.runtime.configure_torch`), builds the model ``polco train`` would build (``--env``, Budgetary
unless given; crowd texts when a data folder is given, the interpreter on), takes one warm-up update, then times
``--updates`` updates of ``learn`` (rollouts and ``train()``, one default batch each: 5,000 steps for PCPO on
Budgetary, 10,000 for TRPO and for the other kinds).
"busy" starts a second process that keeps one core busy (a pure-Python loop) for the whole measurement, as another
job on a shared 2-core machine would. Rows are
interleaved over ``--repeats`` rounds and the best round of each row is reported (a slow spell of the machine
then hits every row alike).

Usage::

    python benchmarks/bench_train.py --data-dir ../shared/hazardworld          # table
    python benchmarks/bench_train.py --data-dir ../shared/hazardworld --json   # one JSON object
    python benchmarks/bench_train.py --data-dir ../shared/hazardworld --env HazardWorld-Relational-v0 \
        --interpreter relational.pt --methods POLCO                           # another kind, its interpreter

POLCO needs a pre-trained interpreter: ``--interpreter FILE``, else a small one (same architecture, so the same
speed) is pre-trained into a temporary folder first.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: The environment as given, before importing sb3_polco sets OMP_WAIT_POLICY in this process: the workers start
#: from it, so a --baseline checkout gets the settings it would get on its own.
ORIGINAL_ENVIRON = dict(os.environ)

#: method -> (algo, policy) as `polco train --algo --policy`
METHODS = {"POLCO": ("pcpo", "PolcoPolicy"), "PN w/ TRPO": ("trpo", "PolcoPolicy"), "CF w/ PCPO": ("pcpo", "CFPolicy")}


def worker(args: argparse.Namespace) -> None:
    """One measurement, in its own process: print ``{"steps_per_s": ...}``."""
    from sb3_polco.cli import training
    from sb3_polco.envs.vec_env import HazardWorldVecEnv

    if hasattr(training, "build_model"):  # else a checkout from before it (--baseline): torch's own set-up
        from sb3_polco.runtime import configure_torch

        configure_torch()

    algo, policy = METHODS[args.worker]
    with tempfile.TemporaryDirectory() as out:
        kwargs = dict(algo=algo, policy=policy, env=args.env, data_dir=args.data_dir, out=out, seed=0,
                      interpreter=args.interpreter if policy == "PolcoPolicy" else None)
        if "device" in training.TrainSettings.__dataclass_fields__:
            kwargs["device"] = args.device
        settings = training.TrainSettings(**kwargs)
        settings.check()
        env = HazardWorldVecEnv(settings.kind, settings.n_envs, seed=0, split="train", data_dir=settings.data_dir)
        if hasattr(training, "build_model"):
            model = training.build_model(settings, env, Path(out))
        else:
            model = training._new_model(settings, env, Path(out), False, print, {})
        batch = model.n_steps * model.n_envs
        model.learn(batch)  # warm-up: first-call allocations, lazy imports
        start = time.perf_counter()
        model.learn(args.updates * batch, reset_num_timesteps=False)
        elapsed = time.perf_counter() - start
    import torch

    setup = (f"torch {torch.__version__}, {torch.get_num_threads()} threads, "
             f"OMP_WAIT_POLICY={os.environ.get('OMP_WAIT_POLICY', 'unset')}, device {args.device}")
    print(json.dumps({"steps_per_s": args.updates * batch / elapsed, "batch": batch, "torch_setup": setup}))


def _measure(method: str, busy: bool, args: argparse.Namespace, interpreter: str, code: str | None = None,
             updates: int | None = None) -> dict:
    """Steps/s of one worker process; ``code``: run another checkout's ``sb3_polco`` (its folder)."""
    command = [sys.executable, __file__, "--worker", method, "--updates", str(updates or args.updates),
               "--interpreter", interpreter, "--device", args.device, "--env", args.env]
    if args.data_dir:
        command += ["--data-dir", os.path.abspath(args.data_dir)]
    env = dict(ORIGINAL_ENVIRON)
    if code is not None:
        env["PYTHONPATH"] = os.path.abspath(code)
    spinner = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if busy else None
    try:
        result = subprocess.run(command, capture_output=True, text=True, check=True, env=env)
    finally:
        if spinner is not None:
            spinner.kill()
            spinner.wait()
    return json.loads(result.stdout.strip().splitlines()[-1])


def _minigrid_steps_per_s(n_steps: int = 20_000) -> float:
    import gymnasium as gym
    import minigrid  # noqa: F401  (registers the MiniGrid ids)

    from sb3_polco.cli.bench import _time_single

    return _time_single(gym.make("MiniGrid-LavaCrossingS9N1-v0"), n_steps, seed=0)


def _small_interpreter(folder: str, data_dir: str | None, env_id: str) -> str:
    from sb3_polco.envs.registration import kind_of
    from sb3_polco.interpreter.io import save_interpreter
    from sb3_polco.interpreter.stage1 import PretrainSettings, pretrain

    path = os.path.join(folder, "interpreter.pt")
    model, report = pretrain(PretrainSettings(kind=kind_of(env_id), trajectories=100, seed=0), data_dir=data_dir,
                             progress=False, log=lambda *_: None)
    save_interpreter(model, path, info=report)
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data-dir", default=os.environ.get("POLCO_DATA_DIR"))
    parser.add_argument("--env", default="HazardWorld-Budgetary-v0", help="the Hazard World id to train on")
    parser.add_argument("--interpreter", help="an interpreter file of the env's kind (default: pre-train a small one)")
    parser.add_argument("--methods", nargs="+", choices=sorted(METHODS), default=list(METHODS))
    parser.add_argument("--updates", type=int, default=3, help="timed updates per measurement (one default batch each)")
    parser.add_argument("--repeats", type=int, default=2, help="interleaved rounds; the best round of each row counts")
    parser.add_argument("--no-busy", action="store_true", help="skip the rows beside a busy process")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--baseline", metavar="DIR",
                        help="also time POLCO with the sb3_polco of another checkout (e.g. a git worktree of an older "
                             "commit), one timed update per row, interleaved with the rest")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--worker", choices=sorted(METHODS), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        worker(args)
        return

    with tempfile.TemporaryDirectory() as folder:
        interpreter = args.interpreter or _small_interpreter(folder, args.data_dir, args.env)
        conditions = [False] if args.no_busy else [False, True]
        best: dict[tuple[str, bool], float] = {}
        minigrid = 0.0
        baseline: dict[bool, float] = {}
        for _ in range(args.repeats):
            minigrid = max(minigrid, _minigrid_steps_per_s())
            for method in args.methods:
                for busy in conditions:
                    measured = _measure(method, busy, args, interpreter)
                    setup = measured["torch_setup"]
                    best[method, busy] = max(best.get((method, busy), 0.0), measured["steps_per_s"])
            if args.baseline:
                for busy in conditions:
                    measured = _measure("POLCO", busy, args, interpreter, code=args.baseline, updates=1)
                    baseline_setup = measured["torch_setup"]
                    baseline[busy] = max(baseline.get(busy, 0.0), measured["steps_per_s"])

    result = {
        "machine": f"{platform.platform()}, {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs",
        "torch_setup": setup,
        "updates": args.updates,
        "repeats": args.repeats,
        "minigrid_steps_per_s": round(minigrid),
        "methods": {
            method: {
                "alone_steps_per_s": round(best[method, False]),
                **({"busy_steps_per_s": round(best[method, True]),
                    "busy_fraction": round(best[method, True] / best[method, False], 3)} if not args.no_busy else {}),
                "x_minigrid": round(best[method, False] / minigrid, 3),
            }
            for method in args.methods
        },
    }
    if args.baseline:
        result["baseline"] = {"code": args.baseline, "torch_setup": baseline_setup,
                              "POLCO_alone_steps_per_s": round(baseline[False]),
                              **({"POLCO_busy_steps_per_s": round(baseline[True])} if not args.no_busy else {})}
    if args.json:
        print(json.dumps(result, indent=2))
        return
    print(f"machine: {result['machine']}; torch: {result['torch_setup']}")
    print(f"MiniGrid single env: {result['minigrid_steps_per_s']:,} steps/s")
    print("| method | alone steps/s | x MiniGrid | beside a busy process | kept |")
    print("|---|---:|---:|---:|---:|")
    for method, row in result["methods"].items():
        busy = f"{row['busy_steps_per_s']:,} | {row['busy_fraction']:.0%}" if "busy_steps_per_s" in row else "- | -"
        print(f"| {method} | {row['alone_steps_per_s']:,} | {row['x_minigrid']:.3f} | {busy} |")
    if args.baseline:
        base = result["baseline"]
        busy = f"{base['POLCO_busy_steps_per_s']:,}" if "POLCO_busy_steps_per_s" in base else "-"
        print(f"baseline ({args.baseline}) torch: {base['torch_setup']}")
        print(f"| POLCO, {args.baseline} | {base['POLCO_alone_steps_per_s']:,} | "
              f"{base['POLCO_alone_steps_per_s'] / minigrid:.3f} | {busy} | |")


if __name__ == "__main__":
    main()
