"""Wall time per update of PCPO vs sb3-contrib TRPO with the same policy network, batch and environment.

One update = collecting ``n_steps * n_envs`` transitions + ``train()``. Both algorithms run in the same process,
interleaved round by round (so that machine load affects both alike); the script prints the median wall time per
update of each and the ratio PCPO / TRPO, the same for the process CPU time (less sensitive to other processes on
a busy machine), and for ``train()`` alone.

Usage::

    python benchmarks/bench_pcpo.py                      # RiskyBandit, 4 envs x 512 steps, 64x64 MLP
    python benchmarks/bench_pcpo.py --env cartpole --projection l2 --rounds 7
"""

import argparse
import platform
import statistics
import time
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from sb3_contrib import TRPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure

from sb3_polco.algos import PCPO
from sb3_polco.algos.common.testing_envs import RiskyBanditEnv


class CartPoleCost(gym.Wrapper):
    """CartPole with ``info["cost"] = 1`` while the cart is right of x = 0.5 (just a cost signal for timing)."""

    def __init__(self) -> None:
        super().__init__(gym.make("CartPole-v1"))

    def step(self, action: Any) -> Any:
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, {**info, "cost": float(obs[0] > 0.5)}


def make_model(algo: str, args: argparse.Namespace) -> TRPO:
    env_cls = RiskyBanditEnv if args.env == "bandit" else CartPoleCost
    env = make_vec_env(env_cls, n_envs=args.n_envs, seed=args.seed)
    kwargs: dict[str, Any] = dict(
        n_steps=args.n_steps,
        batch_size=args.batch_size,
        seed=args.seed,
        device="cpu",
        policy_kwargs=dict(net_arch=[args.hidden, args.hidden]),
    )
    if algo == "PCPO":
        model = PCPO("MlpPolicy", env, cost_limit=args.cost_limit, projection=args.projection, **kwargs)
    else:
        model = TRPO("MlpPolicy", env, **kwargs)
    model.set_logger(configure(None, []))
    return model


def timed_train(model: TRPO, store: list[float]) -> None:
    """Wrap ``model.train`` to record its wall time."""
    train = model.train

    def wrapper() -> None:
        start = time.perf_counter()
        train()
        store.append(time.perf_counter() - start)

    model.train = wrapper  # type: ignore[method-assign]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", choices=["bandit", "cartpole"], default="bandit")
    parser.add_argument("--n-envs", type=int, default=4)
    parser.add_argument("--n-steps", type=int, default=512)
    parser.add_argument("--batch-size", type=int, default=128, help="critic minibatch size")
    parser.add_argument("--hidden", type=int, default=64)
    parser.add_argument("--projection", choices=["kl", "l2"], default="kl")
    parser.add_argument("--cost-limit", type=float, default=3.0)
    parser.add_argument("--updates", type=int, default=5, help="updates per round")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--threads", type=int, default=1, help="torch threads (1: fair on a busy machine)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    th.set_num_threads(args.threads)

    batch = args.n_steps * args.n_envs
    models = {algo: make_model(algo, args) for algo in ("TRPO", "PCPO")}
    update_times: dict[str, list[float]] = {algo: [] for algo in models}
    cpu_times: dict[str, list[float]] = {algo: [] for algo in models}
    train_times: dict[str, list[float]] = {algo: [] for algo in models}
    for algo, model in models.items():
        model.learn(batch, reset_num_timesteps=True)  # warm-up update (not timed)
        timed_train(model, train_times[algo])

    for _ in range(args.rounds):
        for algo, model in models.items():
            start, start_cpu = time.perf_counter(), time.process_time()
            model.learn(args.updates * batch, reset_num_timesteps=False)
            update_times[algo].append((time.perf_counter() - start) / args.updates)
            cpu_times[algo].append((time.process_time() - start_cpu) / args.updates)

    def median(values: list[float]) -> float:
        return statistics.median(values)

    print(f"machine: {platform.platform()}, {platform.processor() or platform.machine()}, torch threads {args.threads}")
    print(
        f"env {args.env}, {args.n_envs} envs x {args.n_steps} steps = batch {batch}, MLP {args.hidden}x{args.hidden}, "
        f"projection {args.projection}, {args.rounds} rounds x {args.updates} updates"
    )
    for algo in models:
        print(
            f"{algo:5s} update {1e3 * median(update_times[algo]):8.1f} ms (CPU {1e3 * median(cpu_times[algo]):6.1f} ms)   "
            f"train() {1e3 * median(train_times[algo]):8.1f} ms   (rounds: "
            + ", ".join(f"{1e3 * t:.0f}" for t in update_times[algo])
            + ")"
        )
    ratios = [p / t for p, t in zip(update_times["PCPO"], update_times["TRPO"], strict=True)]
    # Best round of each: the least disturbed by other processes (the usual estimator on a shared machine).
    print(
        f"best-of-{args.rounds} ratio PCPO/TRPO per update: {min(update_times['PCPO']) / min(update_times['TRPO']):.3f}"
        f" (wall), {min(cpu_times['PCPO']) / min(cpu_times['TRPO']):.3f} (CPU)"
    )
    print(
        f"ratio PCPO/TRPO per update: {median(update_times['PCPO']) / median(update_times['TRPO']):.3f} "
        f"(per-round ratios median {np.median(ratios):.3f}); "
        f"CPU time: {median(cpu_times['PCPO']) / median(cpu_times['TRPO']):.3f}; "
        f"train() only: {median(train_times['PCPO']) / median(train_times['TRPO']):.3f}"
    )


if __name__ == "__main__":
    main()
