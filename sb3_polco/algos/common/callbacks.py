"""A callback that gives any SB3 algorithm (TRPO, PPO, ... baselines) the rollout cost metrics of PCPO."""

from stable_baselines3.common.callbacks import BaseCallback

from sb3_polco.algos.common.costs import EpisodeCostTracker, read_cost_limits, read_costs


class CostLoggerCallback(BaseCallback):
    """
    Log ``rollout/ep_cost_mean`` (OmniSafe ``Metrics/EpCost``) and ``rollout/ep_cost_violation`` (mean of episode
    cost − that episode's limit, Δ_C) for algorithms that ignore costs, with the same keys, window and cost source as
    :class:`~sb3_polco.PCPO` so that baselines and PCPO runs can be compared in one TensorBoard.

    Costs are read from ``info[cost_info_key]`` of every step; the metrics are recorded at the end of each rollout
    and written by the algorithm's next log dump.

    :param cost_limit: fixed per-episode cost limit, or ``None`` to read each episode's limit from
        ``info[cost_limit_info_key]``
    :param cost_info_key: info key of the per-step cost
    :param cost_limit_info_key: info key of the per-episode cost limit (used when ``cost_limit`` is ``None``)
    :param stats_window_size: number of recent episodes the metrics average over (SB3's default: 100)
    :param verbose: verbosity level
    """

    def __init__(
        self,
        cost_limit: float | None = None,
        cost_info_key: str = "cost",
        cost_limit_info_key: str = "cost_limit",
        stats_window_size: int = 100,
        verbose: int = 0,
    ):
        super().__init__(verbose)
        self.cost_limit = cost_limit
        self.cost_info_key = cost_info_key
        self.cost_limit_info_key = cost_limit_info_key
        self.stats_window_size = stats_window_size
        self.tracker: EpisodeCostTracker | None = None

    def _init_callback(self) -> None:
        self.tracker = EpisodeCostTracker(self.training_env.num_envs, self.stats_window_size)

    def _on_rollout_start(self) -> None:
        assert self.tracker is not None
        self.tracker.start_rollout()

    def _on_step(self) -> bool:
        assert self.tracker is not None
        infos, dones = self.locals["infos"], self.locals["dones"]
        costs = read_costs(infos, self.cost_info_key)
        limits = read_cost_limits(infos, self.cost_limit, self.cost_limit_info_key)
        self.tracker.update(costs, limits, dones)
        return True

    def _on_rollout_end(self) -> None:
        assert self.tracker is not None
        self.tracker.record(self.logger)
