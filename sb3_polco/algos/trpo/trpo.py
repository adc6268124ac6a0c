"""TRPO that ignores costs but records them: the paper's "PN w/ TRPO" and "CF w/ TRPO" baselines."""

from __future__ import annotations

from typing import TypeVar

from stable_baselines3.common.type_aliases import MaybeCallback

from sb3_polco.algos.common.cost_trpo import CostTRPO

SelfTRPO = TypeVar("SelfTRPO", bound="TRPO")


class TRPO(CostTRPO):
    """
    sb3-contrib's TRPO (Schulman et al. 2015, https://arxiv.org/abs/1502.05477) with PCPO's cost bookkeeping:
    the reward update is TRPO's and costs are only logged (``rollout/ep_cost_mean``, ``rollout/ep_cost_violation``),
    so the baselines' logs read like PCPO's; the cost head is not trained. Unlike ``sb3_contrib.TRPO`` it
    accepts policies with frozen parameters (a pre-trained interpreter) and takes ``"PolcoPolicy"``.

    The constructor arguments are :class:`sb3_polco.PCPO`'s without the projection (see
    :class:`~sb3_polco.algos.common.cost_trpo.CostTRPO`).
    """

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
