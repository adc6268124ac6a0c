"""TRPO that ignores costs but records them: the paper's "PN w/ TRPO" and "CF w/ TRPO" baselines."""

from sb3_polco.algos.common.cost_trpo import CostTRPO


class TRPO(CostTRPO):
    """
    TRPO (Schulman et al. 2015, https://arxiv.org/abs/1502.05477) with the cost bookkeeping of the family: the
    reward step η H⁻¹g and TRPO's line search (KL <= δ, reward improvement), while costs are logged
    (``rollout/ep_cost_mean``, ``rollout/ep_cost_violation``) and the cost critic fitted, so the baselines' logs read
    like PCPO's. Unlike ``sb3_contrib.TRPO`` it accepts policies with frozen parameters (a pre-trained interpreter),
    sub-samples Dict observations and takes ``"PolcoPolicy"``.
    """
