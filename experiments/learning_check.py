"""Issue 5's learning check: POLCO (PolcoPolicy + PCPO) against PN w/ TRPO at the same env-step budget.

Both use the same pre-trained interpreter (``--interpreter``, or one pre-trained here with seed 0); each
run is ``polco train`` (``sb3_polco.training.train``) in its own folder under ``--out``, so a finished run
is read back, never redone. Runs go ``--workers`` at a time in separate processes, one torch thread each.

    python experiments/learning_check.py --env HazardWorld-Budgetary-v0 --timesteps 2000000 --seeds 0 1 2 \\
        --data-dir ../shared/hazardworld --out runs/learning_check

It prints and writes ``OUT/results.md``: J_R, Δ_C, Δ_RC on the test split per method (mean ± std over
seeds), with the oracle's J_R on the same episodes, env steps and wall time.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import platform
import time
from pathlib import Path

import numpy as np

METHODS = {"POLCO (PN w/ PCPO)": "pcpo", "PN w/ TRPO": "trpo"}


def _run(job: dict) -> dict:
    import torch

    torch.set_num_threads(1)
    from sb3_polco.training import TrainSettings, train

    eval_file = Path(job["out"]) / "eval.json"
    if eval_file.exists():
        return json.loads(eval_file.read_text())
    return train(TrainSettings(**job), progress=False, log=lambda message: None)


def _pretrained(args) -> str:
    if args.interpreter:
        return args.interpreter
    from sb3_polco.envs.registration import kind_of
    from sb3_polco.interpreter.io import save_interpreter
    from sb3_polco.interpreter.pretrain import PretrainSettings, pretrain

    path = Path(args.out) / "interpreter.pt"
    if not path.exists():
        model, report = pretrain(PretrainSettings(kind=kind_of(args.env), seed=0), data_dir=args.data_dir,
                                 progress=True, log=print)
        save_interpreter(model, path, info=report)
    return str(path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="HazardWorld-Budgetary-v0")
    parser.add_argument("--timesteps", type=int, default=2_000_000)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--n-envs", type=int, default=50)
    parser.add_argument("--eval-episodes", type=int, default=1000)
    parser.add_argument("--data-dir", default=None)
    parser.add_argument("--interpreter", default=None)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default="runs/learning_check")
    args = parser.parse_args()

    Path(args.out).mkdir(parents=True, exist_ok=True)
    interpreter = _pretrained(args)
    jobs = [
        dict(env=args.env, algo=algo, policy="PolcoPolicy", timesteps=args.timesteps, n_envs=args.n_envs, seed=seed,
             data_dir=args.data_dir, interpreter=interpreter, eval_episodes=args.eval_episodes,
             out=str(Path(args.out) / f"{algo}-s{seed}"))
        for algo in METHODS.values() for seed in args.seeds
    ]
    start = time.perf_counter()
    with mp.get_context("spawn").Pool(args.workers) as pool:
        summaries = pool.map(_run, jobs)
    wall = time.perf_counter() - start

    lines = [f"{args.env}, {args.timesteps:,} env steps per run, seeds {args.seeds}, test split, "
             f"{args.eval_episodes} episodes per run; {platform.processor() or platform.machine()}, "
             f"{args.workers} runs in parallel, wall time {wall / 60:.0f} min for all runs", "",
             "| method | J_R | Δ_C | Δ_RC | violating episodes | oracle J_R | train time per run |",
             "|---|---|---|---|---|---|---|"]
    for name, algo in METHODS.items():
        rows = [s for job, s in zip(jobs, summaries) if job["algo"] == algo]
        metric = {key: np.array([r["overall"][key] for r in rows]) for key in
                  ("J_R", "delta_C", "delta_RC", "violation_rate", "oracle_J_R")}
        train_s = np.mean([r["timings"]["train_s"] for r in rows])
        lines.append(f"| {name} | {metric['J_R'].mean():.2f} ± {metric['J_R'].std():.2f} | "
                     f"{metric['delta_C'].mean():+.2f} ± {metric['delta_C'].std():.2f} | "
                     f"{metric['delta_RC'].mean():.2f} ± {metric['delta_RC'].std():.2f} | "
                     f"{100 * metric['violation_rate'].mean():.0f}% | {metric['oracle_J_R'].mean():.2f} | "
                     f"{train_s / 60:.0f} min |")
    text = "\n".join(lines) + "\n"
    (Path(args.out) / "results.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
