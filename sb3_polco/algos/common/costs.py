"""Reading costs from ``info`` dicts and tracking per-episode costs, shared by the algorithms and the callback.

Logged keys and their OmniSafe counterparts:

================================  ======================  ===============================================
SB3 key                           OmniSafe                meaning
================================  ======================  ===============================================
``rollout/ep_cost_mean``          ``Metrics/EpCost``      mean undiscounted episode cost (true env cost)
``rollout/ep_cost_violation``     (none; EpCost − limit)  mean of (episode cost − that episode's limit), Δ_C
================================  ======================  ===============================================
"""

from collections import deque
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
from stable_baselines3.common.logger import Logger


def read_info_values(infos: Sequence[dict[str, Any]], key: str, what: str, hint: str = "") -> np.ndarray:
    """
    One float per env from ``info[key]``, with an error that names the key when an env does not provide it.

    :param infos: the infos returned by ``VecEnv.step``
    :param key: the info key to read
    :param what: what the value is, for the error message (e.g. "per-step cost")
    :param hint: how to fix a missing key, appended to the error message
    :return: array of shape ``(len(infos),)``
    """
    try:
        return np.array([float(info[key]) for info in infos], dtype=np.float32)
    except KeyError:
        raise KeyError(
            f"The environment's step info has no {key!r} key, which is read as the {what}. "
            f"Make the env put it in `info[{key!r}]`{hint}."
        ) from None


def read_costs(infos: Sequence[dict[str, Any]], cost_info_key: str = "cost") -> np.ndarray:
    """
    The per-step cost of every env, ``info[cost_info_key]``.

    :param infos: the infos returned by ``VecEnv.step``
    :param cost_info_key: info key of the per-step cost
    :return: array of shape ``(n_envs,)``
    """
    hint = " (for envs that return the cost as a 6th element of `step`, wrap them in `CostInfoWrapper`)"
    return read_info_values(infos, cost_info_key, "per-step cost", hint)


def read_cost_limits(
    infos: Sequence[dict[str, Any]], cost_limit: float | None = None, cost_limit_info_key: str = "cost_limit"
) -> np.ndarray:
    """
    The cost limit of the episode each env is in: ``cost_limit`` if given, else ``info[cost_limit_info_key]``.

    :param infos: the infos returned by ``VecEnv.step``
    :param cost_limit: a fixed per-episode cost limit, or ``None`` to read it from the infos
    :param cost_limit_info_key: info key of the per-episode cost limit
    :return: array of shape ``(n_envs,)``
    """
    if cost_limit is not None:
        return np.full(len(infos), cost_limit, dtype=np.float32)
    hint = ", or pass a fixed `cost_limit=<float>`"
    return read_info_values(infos, cost_limit_info_key, "episode's cost limit (because `cost_limit=None`)", hint)


class NonFiniteError(ValueError):
    """A NaN or infinity where training needs a number (a reward, cost, limit, loss or gradient)."""


def check_finite(values: np.ndarray, what: str, step: int, info_key: str | None = None) -> None:
    """Raise :class:`NonFiniteError` naming the first env whose value is NaN or infinite.

    :param values: one value per env
    :param what: what the values are ("reward", "cost", ...)
    :param step: the algorithm's step count (``num_timesteps``), for the message
    :param info_key: the ``info`` key the values were read from, if any
    """
    finite = np.isfinite(values)
    if finite.all():
        return
    env = int(np.flatnonzero(~finite)[0])
    source = f" (info[{info_key!r}])" if info_key else ""
    raise NonFiniteError(f"non-finite {what}{source} {float(values[env])!r} from env {env} at step {step}: "
                         "training would silently stop moving; fix the environment or the value's source")


class EpisodeCost(NamedTuple):
    """One finished episode: its total (undiscounted) cost, its cost limit and its length."""

    cost: float
    limit: float
    length: int


class EpisodeCostTracker:
    """
    Per-env running episode costs; finished episodes go to a window of the ``window`` most recent ones.

    Also remembers the episodes finished since :meth:`start_rollout`, which PCPO uses for ``b = J_C(π_k) − h``.

    :param n_envs: number of parallel environments
    :param window: number of recent episodes kept (SB3's ``stats_window_size``)
    """

    def __init__(self, n_envs: int, window: int = 100):
        self.n_envs = n_envs
        self.running_cost = np.zeros(n_envs, dtype=np.float64)
        self.running_length = np.zeros(n_envs, dtype=np.int64)
        self.current_limit = np.zeros(n_envs, dtype=np.float64)
        self.episodes: deque[EpisodeCost] = deque(maxlen=window)
        self.rollout_episodes: list[EpisodeCost] = []

    def start_rollout(self) -> None:
        self.rollout_episodes = []

    def update(self, costs: np.ndarray, limits: np.ndarray, dones: np.ndarray) -> None:
        """
        Add one step of every env.

        :param costs: per-env cost of this step
        :param limits: per-env cost limit of the episode this step belongs to
        :param dones: per-env end-of-episode flags (terminated or truncated)
        """
        self.running_cost += costs
        self.running_length += 1
        self.current_limit[:] = limits
        for idx in np.flatnonzero(dones):
            episode = EpisodeCost(float(self.running_cost[idx]), float(limits[idx]), int(self.running_length[idx]))
            self.episodes.append(episode)
            self.rollout_episodes.append(episode)
            self.running_cost[idx] = 0.0
            self.running_length[idx] = 0

    def constraint_value(self, excess: bool = False, margin: float = 0.0, relative: bool = False) -> tuple[float, float]:
        """
        ``b = J_C(π_k) − (h − margin)`` per episode (``excess``: ``E[max(0, C − (h − margin))]``; ``relative``:
        ``E[(C − h) / (h + 1)] + margin``), and the mean episode length, from the most recent episodes.

        Uses the episodes finished during the last rollout (they come from the current policy); if none finished,
        the window of recent episodes; if no episode ever finished, the running (partial) episodes, whose cost so
        far is a lower bound of their episode cost.

        :return: ``(b, mean episode length)``
        """
        episodes = self.rollout_episodes or list(self.episodes)
        if episodes:
            costs = np.array([ep.cost for ep in episodes])
            limits = np.array([ep.limit for ep in episodes])
            length = float(np.mean([ep.length for ep in episodes]))
        else:
            costs, limits = self.running_cost, self.current_limit
            length = float(max(np.mean(self.running_length), 1.0))
        if relative:
            return float(np.mean((costs - limits) / (limits + 1.0)) + margin), length
        over = costs - limits + margin
        return float(np.mean(np.maximum(over, 0.0) if excess else over)), length

    def record(self, logger: Logger, prefix: str = "rollout/ep_cost") -> None:
        """
        Record ``{prefix}_mean`` and ``{prefix}_violation`` over the window (nothing before the first episode).

        :param logger: SB3 logger
        :param prefix: key prefix
        """
        if len(self.episodes) == 0:
            return
        costs = np.array([ep.cost for ep in self.episodes])
        limits = np.array([ep.limit for ep in self.episodes])
        logger.record(f"{prefix}_mean", float(np.mean(costs)))
        logger.record(f"{prefix}_violation", float(np.mean(costs - limits)))
