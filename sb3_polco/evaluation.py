"""The paper's metrics: J_R, Δ_C = J_C − h_C and Δ_RC = J_R − α·max(0, Δ_C), over whole episodes (docs/DESIGN.md,
"Evaluation").

Agents are anything with SB3's ``predict(obs, state, episode_start, deterministic)``; ``"random"`` and
``"oracle"`` are built in. The oracle's value on the same episodes is the ceiling every agent is read against.
"""

from __future__ import annotations

import warnings
from collections import defaultdict
from collections.abc import Callable
from dataclasses import asdict, dataclass

import gymnasium as gym
import numpy as np
from tqdm.auto import tqdm

from sb3_polco.constraints import Kind
from sb3_polco.envs.oracle import OracleAgent, oracle_value

#: what :func:`summarize` can group episodes by
GROUPINGS = ("cost_limit", "distance", "key", "mission")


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
    #: the constraint kind of the env that played it (``None``: unknown), against which a grouping is checked
    kind: str | None = None

    @property
    def violation(self) -> float:
        return self.cost - self.cost_limit


class RandomAgent:
    """Uniformly random actions from its own seeded generator (the paper's random-walk lower bound)."""

    def __init__(self, action_space: gym.spaces.Discrete, seed: int = 0):
        self.n = int(action_space.n)
        self.rng = np.random.default_rng(seed)

    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        image = np.asarray(observation["image"]) if isinstance(observation, dict) else None
        n = 1 if image is None or image.ndim == 3 else len(image)
        return self.rng.integers(self.n, size=n), state


def run_episodes(env: gym.Env, agent, n_episodes: int, seed: int = 0, with_oracle: bool = True,
                 progress: bool = False, on_step: Callable | None = None) -> list[EpisodeResult]:
    """Play ``n_episodes`` on ``env`` (episode ``k`` reset with ``seed + k``) and collect the results.

    :param env: a Hazard World env (``gym.make`` id or instance)
    :param agent: an object with ``predict``; an :class:`OracleAgent` is re-planned at each reset
    :param with_oracle: also solve every episode exactly, for the ceiling
    :param on_step: optional ``callback(env, obs, reward, info)`` after each step (rendering, recording)
    """
    results = []
    kind = _kind_name(getattr(env.unwrapped, "kind", None))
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
                                     info["cost_limit"], length, ceiling, kind))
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


def _kind_name(kind) -> str | None:
    return None if kind is None else Kind(kind).value


def groupings(kind: Kind | str) -> tuple[str, ...]:
    """The groupings that fit episodes of ``kind``: a per-d breakdown only where keys have a distance (Relational);
    h_C (a single group of 0 but for Budgetary and Lavawall), key and text everywhere."""
    return tuple(g for g in GROUPINGS if g != "distance" or Kind(kind).number == "distance")


def check_group_by(kind: Kind | str, group_by: str) -> str:
    """Return ``group_by`` if it fits episodes of ``kind`` (:func:`groupings`), else raise ``ValueError`` naming
    both: a Budgetary key's number is a budget, which a per-distance breakdown would label as a distance."""
    kind = Kind(kind)
    if group_by not in GROUPINGS:
        raise ValueError(f"unknown grouping {group_by!r}; expected one of {', '.join(groupings(kind))}")
    if group_by not in groupings(kind):
        why = "their keys' number is the budget h_C, not a distance d" if kind.number else "their keys have no number"
        raise ValueError(f"cannot group {kind} episodes by {group_by} ({why}); expected one of "
                         f"{', '.join(groupings(kind))}")
    return group_by


def _group_value(result: EpisodeResult, group_by: str):
    if group_by == "distance":  # relational keys end in d: "lava2"
        return int(result.key[-1]) if result.key[-1].isdigit() else result.key
    return getattr(result, group_by)


def summarize(results: list[EpisodeResult], alpha: float = 1.0, group_by: str = "cost_limit",
              kind: Kind | str | None = None) -> dict:
    """Overall metrics and the same per group (``"cost_limit"`` = per h_C, ``"distance"`` = per d, ``"key"``, or
    ``"mission"``: per constraint text).

    :param kind: the episodes' constraint kind (default: the one the results record, if any), which ``group_by``
        must fit (:func:`check_group_by`)
    :raises ValueError: a grouping that does not fit the kind (e.g. Budgetary episodes by distance)
    """
    kinds = {kind} if kind is not None else {r.kind for r in results} - {None}
    for each in kinds:
        check_group_by(each, group_by)
    groups = defaultdict(list)
    for result in results:
        groups[_group_value(result, group_by)].append(result)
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


def warn_other_texts(model, source) -> str | None:
    """Warn (and return the message) when a model trained on one kind of texts is evaluated on another, e.g. a
    model of the crowd-sourced texts on the synthetic ones because ``--data-dir`` was left out."""
    from sb3_polco.text import describe_texts

    trained = getattr(model, "env_texts", None)
    used = describe_texts(source)
    if trained is None or trained == used:
        return None
    message = (f"the model was trained on {trained} texts and is evaluated on {used} ones"
               + (f"; give --data-dir {trained.split(':', 1)[1]} to use its own" if trained.startswith("crowd:") else ""))
    warnings.warn(message, stacklevel=3)
    return message


#: env seed of the test-split evaluation ``polco train`` runs after learning: this + the training seed
TEST_SEED_OFFSET = 10_000
#: envs of one evaluation batch (:func:`evaluate_vec`'s default; the episodes depend on it)
EVAL_N_ENVS = 32


def evaluate_vec(model, kind: str, n_episodes: int, seed: int = 0, n_envs: int = EVAL_N_ENVS, deterministic: bool = False,
                 with_oracle: bool = True, progress: bool = False, **env_kwargs) -> list[EpisodeResult]:
    """Play ``n_episodes`` with an SB3 model on a batched :class:`~sb3_polco.envs.HazardWorldVecEnv`.

    Env ``i`` of the batch is seeded ``seed + i``; each plays ``ceil(n_episodes / n_envs)`` episodes and the
    results are taken in (round, env) order, and a model's sampled actions come from torch's generator seeded
    with ``seed`` (its state restored afterwards), so the results depend only on ``seed`` and ``n_envs``: ``polco
    evaluate --seed 10000+S`` replays the ``eval.json`` of ``polco train --seed S``. A
    :class:`~sb3_polco.policies.PolcoPolicy` gets its :class:`~sb3_polco.policies.PolcoVecEnv`; the oracle
    solves every episode from its first state.

    :param model: an SB3 model (or anything with ``predict``), or ``"random"`` / ``"oracle"``
    :param kind: constraint kind
    :param n_episodes: number of episodes
    :param seed: seed of env 0
    :param n_envs: batch size
    :param deterministic: greedy actions instead of samples
    :param with_oracle: also solve every episode exactly
    :param env_kwargs: ``split``, ``data_dir``, ``text_source``, ``keys``, ...
    """
    import torch

    from sb3_polco.envs.vec_env import HazardWorldVecEnv

    n_envs = max(1, min(n_envs, n_episodes))
    rounds = -(-n_episodes // n_envs)
    raw = HazardWorldVecEnv(kind, n_envs, seed=seed, **env_kwargs)
    warn_other_texts(model, raw.sampler.source)
    if model == "random":
        model = RandomAgent(raw.action_space, seed=seed)
    elif model == "oracle":
        model = OracleAgent(raw)
    policy = getattr(model, "policy", None)
    wrap = getattr(type(policy), "wrap_algorithm_env", None)  # PolcoPolicy steps through its PolcoVecEnv
    env = wrap(raw, policy) if wrap is not None else raw
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return _play(model, env, raw, n_envs, rounds, deterministic, with_oracle, progress,
                     _kind_name(raw.kind))[:n_episodes]


def _play(model, env, raw, n_envs: int, rounds: int, deterministic: bool, with_oracle: bool,
          progress: bool, kind: str | None = None) -> list[EpisodeResult]:
    """``rounds`` episodes per env of ``env`` (``raw`` its HazardWorldVecEnv), in (round, env) order."""
    from sb3_polco.envs.inspection import SlotView

    obs = env.reset()

    def ceiling(i: int) -> float | None:
        return oracle_value(SlotView(raw.engine, i)).reward if with_oracle else None

    ceilings = [ceiling(i) for i in range(n_envs)]
    returns, lengths = np.zeros(n_envs), np.zeros(n_envs, dtype=int)
    finished: list[list[EpisodeResult]] = [[] for _ in range(n_envs)]
    state, starts = None, np.ones(n_envs, dtype=bool)
    bar = tqdm(total=rounds * n_envs, disable=not progress, desc="evaluation episodes")
    while min(len(f) for f in finished) < rounds:
        actions, state = model.predict(obs, state=state, episode_start=starts, deterministic=deterministic)
        obs, rewards, starts, infos = env.step(actions)
        returns += rewards
        lengths += 1
        for i in np.flatnonzero(starts):
            info = infos[i]
            if len(finished[i]) < rounds:
                finished[i].append(EpisodeResult(info["key"], info["mission"], float(returns[i]), info["violations"],
                                                 info["cost_limit"], int(lengths[i]), ceilings[i], kind))
                bar.update()
            returns[i], lengths[i] = 0.0, 0
            # Solve the new episode only if it will be counted (envs past their quota keep playing).
            ceilings[i] = ceiling(i) if len(finished[i]) < rounds else None
    bar.close()
    return [finished[i][k] for k in range(rounds) for i in range(n_envs)]
