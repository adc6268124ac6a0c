"""What the text encoder costs a rollout: env steps/s of the batched VecEnv with the interpreter running in
PolcoVecEnv (random actions, no policy), for each interpreter file, measured in alternating blocks in one process so
that the machine's noise falls on every model alike.

The minilm encoder reads a text once per process (its vectors are cached per text) and the interpreter encodes a text
once per episode, so after the first episode of each text a step costs what the default encoder's does. The first
block of each model is reported apart ("cold": the sentence model's load and every first encoding), the rest
("warm") is the steady state.

    python experiments/text_encoder_cost.py --data-dir ../shared/hazardworld --kind budgetary \\
        --model runs/interpreter.pt --model runs/interpreter-minilm.pt --steps 2000 --blocks 5
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch

from sb3_polco.envs import HazardWorldVecEnv
from sb3_polco.interpreter.io import load_interpreter
from sb3_polco.policies.polco_vec_env import PolcoVecEnv


def _block(env: PolcoVecEnv, steps: int, rng: np.random.Generator) -> float:
    """Seconds for ``steps`` VecEnv steps of random actions."""
    start = time.perf_counter()
    for _ in range(steps):
        env.step(rng.integers(0, 4, env.num_envs))
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data-dir", required=True)
    parser.add_argument("--kind", default="budgetary")
    parser.add_argument("--model", action="append", required=True, help="interpreter files (repeat)")
    parser.add_argument("--n-envs", type=int, default=50)
    parser.add_argument("--steps", type=int, default=2000, help="VecEnv steps per block")
    parser.add_argument("--blocks", type=int, default=5, help="blocks per model, the first one cold")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    envs, rngs, seconds = {}, {}, {}
    for path in args.model:
        start = time.perf_counter()
        interpreter = load_interpreter(path, kind=args.kind)
        venv = HazardWorldVecEnv(args.kind, args.n_envs, split="test", data_dir=args.data_dir, seed=args.seed)
        envs[path] = PolcoVecEnv(venv, interpreter)
        envs[path].reset()
        seconds[path] = {"load_s": time.perf_counter() - start, "blocks_s": []}
        rngs[path] = np.random.default_rng(args.seed)
    for _ in range(args.blocks):
        for path in args.model:  # alternate, so slow and fast moments of the machine fall on every model
            seconds[path]["blocks_s"].append(_block(envs[path], args.steps, rngs[path]))
    out = {"settings": vars(args), "models": {}}
    for path, timing in seconds.items():
        blocks = timing["blocks_s"]
        config = envs[path].interpreter.config
        out["models"][path] = {
            "text_encoder": config.text_encoder,
            "load_s": round(timing["load_s"], 2),
            "cold_steps_per_s": round(args.steps * args.n_envs / blocks[0], 1),
            "warm_steps_per_s": round(args.steps * args.n_envs * (len(blocks) - 1) / sum(blocks[1:]), 1)
            if len(blocks) > 1 else None,
        }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
