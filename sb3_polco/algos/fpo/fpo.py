"""Fixed Penalty Optimization (FPO): the POLCO paper's fixed-penalty baseline."""

from typing import Any

import numpy as np

from sb3_polco.algos.common.cost_trpo import CostTRPO


class FPO(CostTRPO):
    """
    Fixed Penalty Optimization (FPO): TRPO on the penalised reward ``r_t − penalty · c_t``.

    The fixed-penalty baseline of POLCO (Yang et al. 2021, "Safe Reinforcement Learning with Natural Language
    Constraints", https://arxiv.org/abs/2010.05150; "PN w/ FPO" in its figures, penalty 1 per unit of cost). The
    policy update is :class:`sb3_polco.TRPO`'s; only the rewards stored in the
    rollout buffer are penalised. ``rollout/ep_rew_mean`` still reports the env's reward, and the cost metrics
    (``rollout/ep_cost_mean``, ``rollout/ep_cost_violation``) are logged as for PCPO. The cost limit only enters the
    violation metric; the penalty does not depend on it. ``value_net`` is fitted to the penalised return.

    :param penalty: cost penalty coefficient (paper: 1.0)
    """

    def __init__(self, policy: Any, env: Any, *, penalty: float = 1.0, _init_setup_model: bool = True, **kwargs: Any):
        if penalty < 0:
            raise ValueError(f"penalty must be >= 0, got {penalty}")
        super().__init__(policy, env, _init_setup_model=False, **kwargs)
        self.penalty = penalty
        if _init_setup_model:
            self._setup_model()

    def _shape_rewards(self, rewards: np.ndarray, costs: np.ndarray) -> np.ndarray:
        # The fixed-penalty objective: every unit of (training) cost costs `penalty` units of reward.
        return (rewards - self.penalty * costs).astype(np.float32)
