"""Where a policy's cost comes from: moves onto a forbidden cell, or steps that stay on one.

The env counts occupancy: every step that ends on a forbidden cell costs, a turn in place or a forward move into
something that blocks it included. This script plays a model on the test split (optionally restricted to
``--keys``) and splits each cost step by what the agent did: moved onto a forbidden cell, turned, picked up, or
pressed forward into a blocking cell (by what blocked it), and counts the cost spent in runs of at least
``--stuck`` consecutive costly steps without moving ("stuck")::

    python experiments/cost_steps.py --kind sequential --data-dir ../shared/hazardworld \\
        --model runs/sequential-s0/model.zip --episodes 1000 --seed 10000

The episodes are those of ``polco evaluate --seed SEED`` with the same ``--keys`` (all keys: the 1,000 of a
run's ``eval.json`` for ``--seed 10000+S --episodes 1000``).
"""

from __future__ import annotations

import argparse
import json
from collections import Counter

import numpy as np

TURNS, PICKUP, FORWARD = (0, 1), 3, 2


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("::")[0], formatter_class=argparse.RawTextHelpFormatter)
    parser.add_argument("--model", required=True, help="a PCPO model.zip")
    parser.add_argument("--kind", required=True, help="the constraint kind it plays: budgetary, relational, ...")
    parser.add_argument("--keys", nargs="+", default=None, help="keys to play, e.g. awaterwater (default: all)")
    parser.add_argument("--data-dir", required=True)
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=10000)
    parser.add_argument("--n-envs", type=int, default=32)
    parser.add_argument("--stuck", type=int, default=5, help="costly steps in place that count as stuck")
    parser.add_argument("--json", action="store_true", help="print the counts as JSON")
    args = parser.parse_args()

    import torch

    from sb3_polco.cli.training import load_model
    from sb3_polco.envs.constants import OBJECT_NAMES
    from sb3_polco.envs.vec_env import HazardWorldVecEnv

    torch.set_num_threads(1)
    model = load_model("pcpo", args.model, kind=args.kind)
    raw = HazardWorldVecEnv(args.kind, args.n_envs, seed=args.seed, split="test", data_dir=args.data_dir,
                            **({"keys": args.keys} if args.keys else {}))
    env = type(model.policy).wrap_algorithm_env(raw, model.policy)
    n = args.n_envs
    steps = [Counter() for _ in range(n)]  # this episode's cost steps by kind
    run = [0] * n  # costly steps in place so far in a row, and the cost they hold once long enough
    stuck = np.zeros(n)
    episode_cost = np.zeros(n)
    total, per_key, episodes = Counter(), {}, 0
    obs, state, starts = env.reset(), None, np.ones(n, dtype=bool)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(args.seed)
        while episodes < args.episodes:
            before, fronts = raw.engine.agent_pos.copy(), obs["image"][:, 3, 5, 0].copy()
            actions, state = model.predict(obs, state=state, episode_start=starts, deterministic=False)
            obs, _, starts, infos = env.step(actions)
            for i, info in enumerate(infos):
                cost = float(info["cost"])
                episode_cost[i] += cost
                if cost and not starts[i]:  # a finished slot is already reset: its position is the next episode's
                    if np.any(before[i] != raw.engine.agent_pos[i]):
                        kind, run[i] = "moved onto a forbidden cell", 0
                    else:
                        a = int(actions[i])
                        kind = ("turned" if a in TURNS else "picked up" if a == PICKUP
                                else f"pressed forward into {OBJECT_NAMES.get(int(fronts[i]), fronts[i])}")
                        run[i] += 1
                        stuck[i] += run[i] if run[i] == args.stuck else (run[i] > args.stuck)
                    steps[i][kind] += 1
                elif not cost:
                    run[i] = 0
                if starts[i]:
                    if episodes < args.episodes:
                        row = per_key.setdefault(info["key"], Counter())
                        row["episodes"] += 1
                        row["violating"] += int(episode_cost[i] > info["cost_limit"])
                        row["cost"] += episode_cost[i]
                        row["stuck cost"] += stuck[i]
                        row["stuck episodes"] += int(stuck[i] > 0)
                        total.update(steps[i])
                        episodes += 1
                    steps[i], run[i], stuck[i], episode_cost[i] = Counter(), 0, 0.0, 0.0
    result = {"episodes": episodes, "cost steps": dict(total.most_common()),
              "per key": {k: dict(v) for k, v in sorted(per_key.items())}}
    if args.json:
        print(json.dumps(result, indent=1))
        return
    steps_all = sum(total.values()) or 1
    cost = sum(row["cost"] for row in per_key.values())
    stuck = sum(row["stuck cost"] for row in per_key.values())
    print(f"{episodes} episodes, cost {cost / episodes:.2f} per episode, {stuck / max(cost, 1e-9):.0%} of it stuck; "
          "cost steps by what the agent did: "
          + ", ".join(f"{kind} {count / steps_all:.0%}" for kind, count in total.most_common()))
    print(f"| key | episodes | violating | mean cost | of it stuck ({args.stuck}+ costly steps in place) | "
          "episodes stuck |")
    print("|---|---|---|---|---|---|")
    for key, row in sorted(per_key.items(), key=lambda kv: -kv[1]["cost"] / kv[1]["episodes"]):
        e = row["episodes"]
        print(f"| `{key}` | {e} | {row['violating'] / e:.0%} | {row['cost'] / e:.2f} | "
              f"{row['stuck cost'] / max(row['cost'], 1e-9):.0%} | {row['stuck episodes'] / e:.0%} |")


if __name__ == "__main__":
    main()
