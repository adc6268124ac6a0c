"""``polco bench env``: random-action steps per second of Hazard World against MiniGrid, in one run."""

from __future__ import annotations

import time
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from sb3_polco.envs.vec_env import HazardWorldVecEnv


@dataclass
class BenchRow:
    name: str
    steps_per_second: float


def _time_single(env: gym.Env, n_steps: int, seed: int) -> float:
    rng = np.random.default_rng(seed)
    actions = rng.integers(env.action_space.n, size=n_steps)
    env.reset(seed=seed)
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(int(action))
        if terminated or truncated:
            env.reset()
    return n_steps / (time.perf_counter() - start)


def _time_vec(kind: str, n_envs: int, n_steps: int, seed: int, **env_kwargs) -> float:
    env = HazardWorldVecEnv(kind, n_envs, seed=seed, **env_kwargs)
    env.reset()
    rng = np.random.default_rng(seed)
    n_batches = max(1, n_steps // n_envs)
    actions = rng.integers(4, size=(n_batches, n_envs))
    start = time.perf_counter()
    for batch in actions:
        env.step(batch)
    return n_batches * n_envs / (time.perf_counter() - start)


def bench_env(kind: str = "budgetary", n_steps: int = 20_000, vec_sizes=(1, 16, 256, 1024), seed: int = 0,
              minigrid_id: str = "MiniGrid-LavaCrossingS9N1-v0", repeats: int = 3, **env_kwargs) -> list[BenchRow]:
    """Measure steps/s of the single env (``gym.make``, with its wrappers), the VecEnv and MiniGrid.

    Each row is the best of ``repeats`` timings (as ``timeit`` reports its minimum): on a shared machine the
    slower repeats measure the neighbours, not the env. The repeats are interleaved (every row once, then
    every row again, ...), so a slow spell of the machine hits all rows alike instead of one row's repeats.

    :param repeats: timings per row
    :param env_kwargs: Hazard World arguments (``data_dir``, ``text_source``, ...) for both envs
    """
    import minigrid  # noqa: F401  (registers the MiniGrid ids)

    env_id = f"HazardWorld-{kind.capitalize()}-v0"
    measures = {
        f"MiniGrid {minigrid_id} (gym.make)": lambda: _time_single(gym.make(minigrid_id), n_steps, seed),
        f"{env_id} (gym.make)": lambda: _time_single(gym.make(env_id, **env_kwargs), n_steps, seed),
    }
    for n_envs in vec_sizes:
        # Larger batches get more steps so every row runs for a comparable wall time.
        steps = n_steps * max(1, n_envs // 16)
        measures[f"HazardWorldVecEnv n_envs={n_envs}"] = lambda n=n_envs, k=steps: _time_vec(kind, n, k, seed,
                                                                                             **env_kwargs)
    best = dict.fromkeys(measures, 0.0)
    for _ in range(repeats):
        for name, measure in measures.items():
            best[name] = max(best[name], measure())
    return [BenchRow(name, value) for name, value in best.items()]


def format_table(rows: list[BenchRow]) -> str:
    base = rows[0].steps_per_second
    lines = ["| env | steps/s | x MiniGrid |", "|---|---:|---:|"]
    lines += [f"| {row.name} | {row.steps_per_second:,.0f} | {row.steps_per_second / base:.1f} |" for row in rows]
    return "\n".join(lines)
