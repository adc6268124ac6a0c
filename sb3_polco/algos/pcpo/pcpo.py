"""Projection-based Constrained Policy Optimization (PCPO) on top of sb3-contrib's TRPO."""

from typing import Any

import torch as th

from sb3_polco.algos.common.cost_trpo import CostTRPO
from sb3_polco.algos.common.projection import PROJECTIONS, PCPOStep, Projection, limit_recovery, pcpo_step

#: the constraints PCPO can keep (see its ``constraint`` argument)
CONSTRAINTS = ("mean", "excess", "relative")


class PCPO(CostTRPO):
    """
    Projection-based Constrained Policy Optimization (PCPO).

    Paper: Yang, Rosca, Narasimhan, Ramadge, "Projection-Based Constrained Policy Optimization", ICLR 2020,
    https://arxiv.org/abs/2010.03152. Used as the policy optimiser of POLCO (Yang et al. 2021, "Safe Reinforcement
    Learning with Natural Language Constraints", https://arxiv.org/abs/2010.05150).

    Each update takes TRPO's reward step inside the trust region δ (``target_kl``), then projects it onto the set of
    policies that satisfy the linearised cost constraint ``J_C(π) <= h``::

        x = H⁻¹g,  η = sqrt(2δ / gᵀx),  ν = max(0, (η aᵀx + b) / aᵀL⁻¹a),  θ ← θ + η x − ν L⁻¹a

    with g, a the gradients of the reward and cost surrogates, H the Fisher matrix (conjugate gradient, as TRPO),
    L = H (``projection="kl"``) or I (``"l2"``), and ``b = J_C(π_k) − h``. Units: ``b`` is per episode (mean over the
    episodes finished in the last rollout of episode cost − that episode's limit) and ``a`` is put in the same
    units by multiplying the per-step cost surrogate by the mean length of those episodes. A backtracking line
    search accepts a step on the KL bound (δ, or δ + b²/(2 aᵀH⁻¹a) when infeasible, capped at
    ``recovery_kl_factor · δ``) and on the cost surrogate (it may not rise above the slack ``max(0, −b)``), and on
    reward improvement only when no projection was needed (then the update is exactly TRPO's). Reward advantages
    are normalised as in TRPO; cost advantages are only centred, so their scale (the cost) is kept.

    The cost critic ``cost_value_net`` is trained with the reward critic. By default the update trains on the env's
    true cost ``info[cost_info_key]``; see :meth:`_estimate_costs` for estimated costs (POLCO's interpreter).

    The arguments shared with TRPO have sb3-contrib's defaults (the paper uses ``target_kl=1e-3``, ``gamma=0.99``,
    ``gae_lambda=0.95`` and a batch of 10,000 steps; ``polco train`` uses 5,000 on Budgetary); ``polco train``'s are in
    :func:`sb3_polco.algos.defaults.default_hyperparameters`.

    :param projection: ``"kl"`` (project in the Fisher norm, L = H) or ``"l2"`` (Euclidean, L = I)
    :param recovery_kl_factor: an infeasible (recovery) step may reach a KL of at most
        ``min(δ + b²/(2 aᵀH⁻¹a), recovery_kl_factor · δ)``; longer ones are shortened along the same direction.
        ``None``: the paper's bound only. Not in the paper: when b is large and aᵀH⁻¹a small (a policy far above
        its limit, nearly deterministic) the linearised projection asks for a step far outside the region where
        the linearisation holds, and taking it collapses the policy (see docs/PCPO.md)
    :param cost_limit_margin: enforce ``J_C <= h − margin`` instead of ``J_C <= h`` (b is raised by the margin).
        Not in the paper: the projection uses a linearised constraint and a noisy estimate of b, so the constraint
        value ends up hovering around 0, half of the time above it; a margin moves that band below the limit
        (docs/RESULTS.md)
    :param constraint: ``"mean"`` (the paper's: the mean over episodes of episode cost − that episode's limit is
        kept <= 0) or ``"excess"`` (the mean of max(0, episode cost − limit) is kept <= 0: each episode's overspending
        counts, and under-spending a large budget no longer pays for a small one; the costs the critic and the cost
        surrogate see are then the per-step excess over the budget) or ``"relative"`` (the mean of
        (episode cost − limit) / (limit + 1) is kept <= −margin: an episode's over- or under-spending in units of its
        budget, so under-spending a large budget earns a small budget less; the costs trained on are c / (h + 1))
    """

    constrained = True

    def __init__(
        self,
        policy: Any,
        env: Any,
        *,
        projection: Projection = "kl",
        recovery_kl_factor: float | None = 10.0,
        cost_limit_margin: float = 0.0,
        constraint: str = "mean",
        _init_setup_model: bool = True,
        **kwargs: Any,
    ):
        if projection not in PROJECTIONS:
            raise ValueError(f"projection must be one of {PROJECTIONS}, got {projection!r}")
        if recovery_kl_factor is not None and recovery_kl_factor < 1.0:
            raise ValueError(f"recovery_kl_factor must be >= 1 (or None), got {recovery_kl_factor}")
        if constraint not in CONSTRAINTS:
            raise ValueError(f"constraint must be one of {CONSTRAINTS}, got {constraint!r}")
        if cost_limit_margin < 0:
            raise ValueError(f"cost_limit_margin must be >= 0, got {cost_limit_margin}")
        super().__init__(policy, env, _init_setup_model=False, **kwargs)
        self.projection = projection
        self.recovery_kl_factor = recovery_kl_factor
        self.cost_limit_margin = float(cost_limit_margin)
        self.constraint = constraint
        if _init_setup_model:
            self._setup_model()

    def _step_direction(self, g: th.Tensor, a: th.Tensor, b: float, fisher_product, solve_fisher) -> PCPOStep:
        """The reward step projected onto ``aᵀd + b <= 0`` (:func:`~sb3_polco.algos.common.projection.pcpo_step`),
        a recovery step shortened to ``recovery_kl_factor · δ``."""
        direction = pcpo_step(g, a, b, self.target_kl, fisher_product, solve_fisher, projection=self.projection)
        if self.recovery_kl_factor is not None:
            direction = limit_recovery(direction, self.recovery_kl_factor * self.target_kl)
        return direction
