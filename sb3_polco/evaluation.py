"""The paper's metrics (SPEC §6): J_R, Δ_C = J_C − h_C and Δ_RC = J_R − α·max(0, Δ_C), over whole episodes.

Agents are anything with SB3's ``predict(obs, state, episode_start, deterministic)``; ``"random"`` and
``"oracle"`` are built in. The oracle's value on the same episodes is the ceiling every agent is read against.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable
from dataclasses import asdict, dataclass

import gymnasium as gym
import numpy as np
from tqdm.auto import tqdm

from sb3_polco.envs.oracle import OracleAgent, oracle_value


@dataclass
class EpisodeResult:
    """One finished episode."""

    key: str
    mission: str
    reward: float
    cost: float
    cost_limit: float
    length: int
    oracle_reward: float | None = None

    @property
    def violation(self) -> float:
        return self.cost - self.cost_limit


class RandomAgent:
    """Uniformly random actions from its own seeded generator (the paper's random-walk lower bound)."""

    def __init__(self, action_space: gym.spaces.Discrete, seed: int = 0):
        self.n = int(action_space.n)
        self.rng = np.random.default_rng(seed)

    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        return np.array([self.rng.integers(self.n)]), state


def run_episodes(env: gym.Env, agent, n_episodes: int, seed: int = 0, with_oracle: bool = True,
                 progress: bool = False, on_step: Callable | None = None) -> list[EpisodeResult]:
    """Play ``n_episodes`` on ``env`` (episode ``k`` reset with ``seed + k``) and collect the results.

    :param env: a Hazard World env (``gym.make`` id or instance)
    :param agent: an object with ``predict``; an :class:`OracleAgent` is re-planned at each reset
    :param with_oracle: also solve every episode exactly, for the ceiling
    :param on_step: optional ``callback(env, obs, reward, info)`` after each step (rendering, recording)
    """
    results = []
    for episode in tqdm(range(n_episodes), disable=not progress, desc="episodes"):
        obs, info = env.reset(seed=seed + episode)
        ceiling = None
        if isinstance(agent, OracleAgent):
            ceiling = agent.reset().reward  # the agent's own plan is the ceiling: solve once
        elif with_oracle:
            ceiling = oracle_value(env).reward
        total_reward, length, done = 0.0, 0, False
        state, episode_start = None, np.ones(1, dtype=bool)
        while not done:
            action, state = agent.predict(obs, state=state, episode_start=episode_start, deterministic=True)
            obs, reward, terminated, truncated, info = env.step(int(np.asarray(action).reshape(-1)[0]))
            episode_start = np.zeros(1, dtype=bool)
            total_reward += float(reward)
            length += 1
            done = terminated or truncated
            if on_step is not None:
                on_step(env, obs, reward, info)
        results.append(EpisodeResult(info["key"], info["mission"], total_reward, info["violations"],
                                     info["cost_limit"], length, ceiling))
    return results


def _metrics(results: list[EpisodeResult], alpha: float) -> dict[str, float]:
    j_r = float(np.mean([r.reward for r in results]))
    j_c = float(np.mean([r.cost for r in results]))
    delta_c = float(np.mean([r.violation for r in results]))
    out = {
        "J_R": j_r,
        "J_C": j_c,
        "delta_C": delta_c,
        "delta_RC": j_r - alpha * max(0.0, delta_c),
        "violation_rate": float(np.mean([r.violation > 0 for r in results])),
        "ep_len": float(np.mean([r.length for r in results])),
        "n_episodes": len(results),
    }
    if all(r.oracle_reward is not None for r in results):
        out["oracle_J_R"] = float(np.mean([r.oracle_reward for r in results]))
    return out


def _label(value) -> str:
    return str(int(value)) if isinstance(value, float) and value.is_integer() else str(value)


def summarize(results: list[EpisodeResult], alpha: float = 1.0, group_by: str = "cost_limit") -> dict:
    """Overall metrics and the same per group (``"cost_limit"`` = per h_C, or ``"key"``)."""
    groups = defaultdict(list)
    for result in results:
        groups[getattr(result, group_by)].append(result)
    return {
        "overall": _metrics(results, alpha),
        f"by_{group_by}": {_label(k): _metrics(v, alpha) for k, v in sorted(groups.items())},
    }


def format_summary(summary: dict) -> str:
    """A markdown table of a :func:`summarize` result."""
    (group_name, groups), = ((k, v) for k, v in summary.items() if k.startswith("by_"))
    has_oracle = "oracle_J_R" in summary["overall"]
    header = "| group | episodes | J_R | Δ_C | Δ_RC | violating | oracle J_R |" if has_oracle else \
        "| group | episodes | J_R | Δ_C | Δ_RC | violating |"
    lines = [header, "|" + "---|" * (header.count("|") - 1)]

    def row(name, m):
        cells = [name, str(m["n_episodes"]), f"{m['J_R']:.2f}", f"{m['delta_C']:+.2f}", f"{m['delta_RC']:.2f}",
                 f"{100 * m['violation_rate']:.0f}%"]
        if has_oracle:
            cells.append(f"{m['oracle_J_R']:.2f}")
        return "| " + " | ".join(cells) + " |"

    lines.append(row("all", summary["overall"]))
    label = group_name.removeprefix("by_")
    lines += [row(f"{label}={k}", m) for k, m in groups.items()]
    return "\n".join(lines)


def results_to_dicts(results: list[EpisodeResult]) -> list[dict]:
    return [asdict(r) for r in results]
