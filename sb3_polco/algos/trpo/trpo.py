"""TRPO that ignores costs but records them: the paper's "PN w/ TRPO" and "CF w/ TRPO" baselines."""

from __future__ import annotations

from typing import TypeVar

from stable_baselines3.common.type_aliases import MaybeCallback

from sb3_polco.algos.pcpo.pcpo import PCPO

SelfTRPO = TypeVar("SelfTRPO", bound="TRPO")


class TRPO(PCPO):
    """
    TRPO (Schulman et al. 2015, https://arxiv.org/abs/1502.05477) with PCPO's cost bookkeeping: PCPO's update with
    the projection switched off, i.e. the reward step η H⁻¹g and TRPO's line search (KL <= δ, reward improvement);
    costs are logged (``rollout/ep_cost_mean``, ``rollout/ep_cost_violation``) and the cost critic fitted, so the
    baselines' logs read like PCPO's. Unlike ``sb3_contrib.TRPO`` it accepts policies with frozen parameters (a
    pre-trained interpreter), sub-samples Dict observations and takes ``"PolcoPolicy"``.

    The constructor arguments are :class:`sb3_polco.PCPO`'s (``projection`` and ``recovery_kl_factor`` are unused).
    """

    constrained = False

    def learn(
        self: SelfTRPO,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1,
        tb_log_name: str = "TRPO",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfTRPO:
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )
