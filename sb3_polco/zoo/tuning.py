"""rl-zoo's ``-optimize`` for PCPO, TRPO and FPO: Optuna samplers and a cost-aware objective.

rl-zoo has no sampler for these algorithms and scores a trial by its mean evaluation reward, which for a safe-RL
method rewards the most violating policy. :func:`register_tuning` (called by ``python -m sb3_polco.zoo train
-optimize`` on a Hazard World env) adds

- :func:`sample_params` to ``rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER`` for every sb3_polco algorithm name: the
  trust region δ, the update size, GAE λ and the critic and CG iterations. The config entry's other keys, the
  policy and its interpreter included, stay as they are (rl-zoo updates the entry with the sampled values);
- :class:`CostTrialEvalCallback` in place of rl-zoo's ``TrialEvalCallback``: Optuna gets Δ_RC = J_R − max(0, Δ_C),
  the paper's reward-cost trade-off, instead of J_R, from episodes with sampled actions.

Both are put back when the run ends.
"""

from __future__ import annotations

import contextlib
from typing import Any

from sb3_polco.algos.common.callbacks import CostEvalCallback
from sb3_polco.zoo.config import FILE_ALGOS

#: env steps per update the sampler chooses from (the defaults' 10,000 in the middle)
BATCH_STEPS = (5_000, 10_000, 20_000)


def sample_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """One trial's hyperparameters (rl-zoo's sampler signature)."""
    batch_steps = trial.suggest_categorical("batch_steps", list(BATCH_STEPS))
    params = {
        "n_steps": max(1, batch_steps // n_envs),
        "target_kl": trial.suggest_float("target_kl", 0.005, 0.05, log=True),
        "gae_lambda": trial.suggest_categorical("gae_lambda", [0.9, 0.95, 0.98]),
        "n_critic_updates": trial.suggest_int("n_critic_updates", 3, 10),
        "cg_max_steps": trial.suggest_int("cg_max_steps", 5, 15),
    }
    trial.set_user_attr("n_steps", params["n_steps"])
    return params


def convert_params(sampled: dict[str, Any]) -> dict[str, Any]:
    """A trial's Optuna parameters as hyperparameters (rl-zoo's converter signature): ``batch_steps`` stays a
    count of env steps per update, the rest as sampled."""
    return dict(sampled)


class SampledCostEvalCallback(CostEvalCallback):
    """:class:`~sb3_polco.CostEvalCallback` with sampled actions whatever rl-zoo asks (it asks for greedy ones on
    every non-Atari env): the protocol of the paper and of ``polco evaluate``, and a greedy Hazard World policy
    turns in place (J_R 0, cost 0)."""

    def __init__(self, *args, **kwargs):
        kwargs["deterministic"] = False
        super().__init__(*args, **kwargs)


class CostTrialEvalCallback(SampledCostEvalCallback):
    """rl-zoo's ``TrialEvalCallback`` on the cost-aware evaluation: reports Δ_RC = J_R − max(0, Δ_C) to Optuna
    after each evaluation (and lets it prune), and leaves it in ``last_mean_reward``, which rl-zoo's objective
    returns."""

    def __init__(self, eval_env, trial, n_eval_episodes: int = 5, eval_freq: int = 10000, deterministic: bool = True,
                 verbose: int = 0, best_model_save_path: str | None = None, log_path: str | None = None):
        super().__init__(eval_env=eval_env, n_eval_episodes=n_eval_episodes, eval_freq=eval_freq,
                         deterministic=deterministic, verbose=verbose, best_model_save_path=best_model_save_path,
                         log_path=log_path)
        self.trial = trial
        self.eval_idx = 0
        self.is_pruned = False

    def _on_step(self) -> bool:
        if not (self.eval_freq > 0 and self.n_calls % self.eval_freq == 0):
            return True
        super()._on_step()
        result = self.last_evaluation
        self.last_mean_reward = result.mean_reward - max(0.0, result.cost_violation)
        self.eval_idx += 1
        self.trial.report(self.last_mean_reward, self.eval_idx)
        if self.trial.should_prune():
            self.is_pruned = True
            return False
        return True


@contextlib.contextmanager
def register_tuning():
    """While ``-optimize`` runs: the samplers, converters and the cost-aware trial callback in rl-zoo's tables."""
    from rl_zoo3 import exp_manager, hyperparams_opt

    # exp_manager imported the two dicts themselves: updating them in place reaches its objective.
    added = [name for name in FILE_ALGOS if name not in hyperparams_opt.HYPERPARAMS_SAMPLER]
    saved_sampler = {name: hyperparams_opt.HYPERPARAMS_SAMPLER.get(name) for name in FILE_ALGOS}
    saved_converter = {name: hyperparams_opt.HYPERPARAMS_CONVERTER.get(name) for name in FILE_ALGOS}
    saved_callback = exp_manager.TrialEvalCallback
    for name in FILE_ALGOS:
        hyperparams_opt.HYPERPARAMS_SAMPLER[name] = sample_params
        hyperparams_opt.HYPERPARAMS_CONVERTER[name] = convert_params
    exp_manager.TrialEvalCallback = CostTrialEvalCallback
    try:
        yield added
    finally:
        exp_manager.TrialEvalCallback = saved_callback
        for table, saved in ((hyperparams_opt.HYPERPARAMS_SAMPLER, saved_sampler),
                             (hyperparams_opt.HYPERPARAMS_CONVERTER, saved_converter)):
            for name, value in saved.items():
                if value is None:
                    table.pop(name, None)
                else:
                    table[name] = value
