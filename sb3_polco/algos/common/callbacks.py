"""Callbacks with costs: the rollout cost metrics of PCPO for any SB3 algorithm, and a cost-aware ``EvalCallback``."""

from __future__ import annotations

import os

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback
from stable_baselines3.common.vec_env import sync_envs_normalization

from sb3_polco.algos.common.costs import EpisodeCostTracker, read_cost_limits, read_costs
from sb3_polco.algos.common.evaluation import CostEvaluation, evaluate_policy_with_costs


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


class CostEvalCallback(EvalCallback):
    """
    SB3's ``EvalCallback`` for safe RL: it evaluates with :func:`evaluate_policy_with_costs` and

    - logs ``eval/mean_reward``, ``eval/mean_ep_length``, ``eval/mean_cost`` (J_C), ``eval/cost_violation``
      (Δ_C: mean of episode cost − limit) and ``eval/violation_rate``;
    - stores ``costs`` and ``cost_limits`` (one row per evaluation, one value per episode) in ``evaluations.npz``
      beside SB3's ``timesteps``, ``results`` and ``ep_lengths``;
    - saves ``best_model.zip`` by feasibility first, then reward: a model whose Δ_C <= 0 beats any that violates;
      among feasible ones the higher J_R wins, among violating ones the lower Δ_C (picking by reward alone would
      keep the most violating model).

    Takes every argument of ``EvalCallback``, plus:

    :param cost_limit: a fixed per-episode limit, or ``None`` to read it from ``info[cost_limit_info_key]``
    :param cost_info_key: info key of the per-step cost
    :param cost_limit_info_key: info key of the per-episode limit
    """

    def __init__(self, *args, cost_limit: float | None = None, cost_info_key: str = "cost",
                 cost_limit_info_key: str = "cost_limit", **kwargs):
        super().__init__(*args, **kwargs)
        self.cost_limit = cost_limit
        self.cost_info_key = cost_info_key
        self.cost_limit_info_key = cost_limit_info_key
        self.evaluations_costs: list[list[float]] = []
        self.evaluations_cost_limits: list[list[float]] = []
        self.last_evaluation: CostEvaluation | None = None
        self.best_evaluation: CostEvaluation | None = None

    @staticmethod
    def is_better(new: CostEvaluation, best: CostEvaluation | None) -> bool:
        """Feasibility first (Δ_C <= 0), then J_R among feasible models, Δ_C among violating ones."""
        if best is None:
            return True
        new_ok, best_ok = new.cost_violation <= 0, best.cost_violation <= 0
        if new_ok != best_ok:
            return new_ok
        return new.mean_reward > best.mean_reward if new_ok else new.cost_violation < best.cost_violation

    def _on_step(self) -> bool:
        if not (self.eval_freq > 0 and self.n_calls % self.eval_freq == 0):
            return True
        if self.model.get_vec_normalize_env() is not None:
            sync_envs_normalization(self.training_env, self.eval_env)
        result = evaluate_policy_with_costs(
            self.model, self.eval_env, n_eval_episodes=self.n_eval_episodes, deterministic=self.deterministic,
            render=self.render, warn=self.warn, cost_limit=self.cost_limit, cost_info_key=self.cost_info_key,
            cost_limit_info_key=self.cost_limit_info_key)
        self.last_evaluation = result
        self.last_mean_reward = result.mean_reward
        if self.log_path is not None:
            self.evaluations_timesteps.append(self.num_timesteps)
            self.evaluations_results.append(result.rewards.tolist())
            self.evaluations_length.append(result.lengths.tolist())
            self.evaluations_costs.append(result.costs.tolist())
            self.evaluations_cost_limits.append(result.cost_limits.tolist())
            np.savez(self.log_path, timesteps=self.evaluations_timesteps, results=self.evaluations_results,
                     ep_lengths=self.evaluations_length, costs=self.evaluations_costs,
                     cost_limits=self.evaluations_cost_limits)
        if self.verbose >= 1:
            print(f"Eval num_timesteps={self.num_timesteps}, episode_reward={result.mean_reward:.2f} "
                  f"+/- {np.std(result.rewards):.2f}, episode_cost={result.mean_cost:.2f}, "
                  f"cost_violation={result.cost_violation:+.2f}")
        for key, value in (("mean_reward", result.mean_reward), ("mean_ep_length", float(np.mean(result.lengths))),
                           ("mean_cost", result.mean_cost), ("cost_violation", result.cost_violation),
                           ("violation_rate", result.violation_rate)):
            self.logger.record(f"eval/{key}", value)
        self.logger.record("time/total_timesteps", self.num_timesteps, exclude="tensorboard")
        self.logger.dump(self.num_timesteps)

        continue_training = True
        if self.is_better(result, self.best_evaluation):
            if self.verbose >= 1:
                print("New best model (feasibility first, then reward)")
            self.best_evaluation = result
            self.best_mean_reward = result.mean_reward
            if self.best_model_save_path is not None:
                self.model.save(os.path.join(self.best_model_save_path, "best_model"))
            if self.callback_on_new_best is not None:
                continue_training = self.callback_on_new_best.on_step()
        if self.callback is not None:
            continue_training = continue_training and self._on_event()
        return continue_training


class UpdateLineCallback(BaseCallback):
    """
    One line per policy update: env steps (and the share of the run done), the mean episode reward and cost over the
    recent episodes (SB3's window), the cost violation Δ_C, and the env steps per second since the start::

        update 12/100  120,000 steps (12%)  reward 3.21  cost 5.40  Δ_C +2.71  5,130 steps/s

    :param log: where the lines go (``polco train``: stderr)
    :param total_timesteps: the run's target step count, for the share done (``None``: not shown)
    """

    def __init__(self, log=print, total_timesteps: int | None = None):
        super().__init__()
        self.log = log
        self.total_timesteps = total_timesteps
        self._printed_updates = 0
        self._start: tuple[float, int] | None = None

    def _on_training_start(self) -> None:
        import time

        self._start = (time.perf_counter(), self.model.num_timesteps)
        self._printed_updates = self.model._n_updates

    def _on_rollout_start(self) -> None:
        self._print_update()

    def _on_training_end(self) -> None:
        self._print_update()

    def _on_step(self) -> bool:
        return True

    def _print_update(self) -> None:
        import time

        model = self.model
        if model._n_updates == self._printed_updates or self._start is None:
            return
        self._printed_updates = model._n_updates
        steps = model.num_timesteps
        parts = [f"update {model._n_updates}"]
        if self.total_timesteps:
            parts[0] += f"/{-(-self.total_timesteps // (model.n_steps * model.n_envs))}"
            parts.append(f"{steps:,} steps ({steps / self.total_timesteps:.0%})")
        else:
            parts.append(f"{steps:,} steps")
        if model.ep_info_buffer:
            parts.append(f"reward {np.mean([info['r'] for info in model.ep_info_buffer]):.2f}")
        tracker = getattr(model, "_ep_cost_tracker", None)
        if tracker is not None and tracker.episodes:
            costs = np.array([ep.cost for ep in tracker.episodes])
            limits = np.array([ep.limit for ep in tracker.episodes])
            parts.append(f"cost {costs.mean():.2f}  Δ_C {np.mean(costs - limits):+.2f}")
        elapsed = time.perf_counter() - self._start[0]
        if elapsed > 0:
            parts.append(f"{(steps - self._start[1]) / elapsed:,.0f} steps/s")
        self.log("  ".join(parts))


class OmniSafeNamesCallback(BaseCallback):
    """
    Also log the episode metrics under OmniSafe's names, for dashboards and scripts written for OmniSafe:
    ``Metrics/EpRet``, ``Metrics/EpCost`` and ``Metrics/EpLen`` (the same windows as SB3's ``rollout/ep_rew_mean``,
    PCPO's ``rollout/ep_cost_mean`` and ``rollout/ep_len_mean``), recorded at the end of each rollout.
    """

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        model = self.model
        if model.ep_info_buffer:
            self.logger.record("Metrics/EpRet", float(np.mean([info["r"] for info in model.ep_info_buffer])))
            self.logger.record("Metrics/EpLen", float(np.mean([info["l"] for info in model.ep_info_buffer])))
        tracker = getattr(model, "_ep_cost_tracker", None)
        if tracker is not None and tracker.episodes:
            self.logger.record("Metrics/EpCost", float(np.mean([ep.cost for ep in tracker.episodes])))
