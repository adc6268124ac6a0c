"""Constrained policy optimisation for Stable-Baselines3: PCPO, the FPO baseline, and cost logging for any algorithm."""

from sb3_polco.algos.common.callbacks import CostEvalCallback, CostLoggerCallback, OmniSafeNamesCallback
from sb3_polco.algos.common.costs import NonFiniteError
from sb3_polco.algos.common.evaluation import CostEvaluation, evaluate_policy_with_costs
from sb3_polco.algos.common.safe_load import UnsafeModelError
from sb3_polco.algos.common.wrappers import CostInfoWrapper, CostMonitor, EpisodeCost
from sb3_polco.algos.fpo import FPO
from sb3_polco.algos.pcpo import PCPO
from sb3_polco.algos.pcpo.policies import CostActorCriticPolicy, CostMultiInputActorCriticPolicy, policy_aliases
from sb3_polco.algos.trpo import TRPO

__all__ = [
    "FPO",
    "PCPO",
    "TRPO",
    "CostActorCriticPolicy",
    "CostEvalCallback",
    "CostEvaluation",
    "CostInfoWrapper",
    "CostLoggerCallback",
    "CostMonitor",
    "CostMultiInputActorCriticPolicy",
    "EpisodeCost",
    "NonFiniteError",
    "OmniSafeNamesCallback",
    "UnsafeModelError",
    "evaluate_policy_with_costs",
    "policy_aliases",
]
