"""Constrained policy optimisation for Stable-Baselines3: PCPO, the FPO baseline, and cost logging for any algorithm.

The names below are imported on first use, so that the torch-free parts (``sb3_polco.algos.defaults``) load alone.
"""

from sb3_polco.lazy import lazy_exports

#: public name -> the module that defines it
_EXPORTS = {
    "CostEvalCallback": "sb3_polco.algos.common.callbacks",
    "CostLoggerCallback": "sb3_polco.algos.common.callbacks",
    "OmniSafeNamesCallback": "sb3_polco.algos.common.callbacks",
    "NonFiniteError": "sb3_polco.algos.common.costs",
    "CostEvaluation": "sb3_polco.algos.common.evaluation",
    "evaluate_policy_with_costs": "sb3_polco.algos.common.evaluation",
    "UnsafeModelError": "sb3_polco.algos.common.safe_load",
    "CostInfoWrapper": "sb3_polco.algos.common.wrappers",
    "CostMonitor": "sb3_polco.algos.common.wrappers",
    "EpisodeCost": "sb3_polco.algos.common.wrappers",
    "FPO": "sb3_polco.algos.fpo",
    "PCPO": "sb3_polco.algos.pcpo",
    "CostActorCriticPolicy": "sb3_polco.algos.pcpo.policies",
    "CostMultiInputActorCriticPolicy": "sb3_polco.algos.pcpo.policies",
    "policy_aliases": "sb3_polco.algos.pcpo.policies",
    "TRPO": "sb3_polco.algos.trpo",
}

__getattr__, __dir__ = lazy_exports(__name__, globals(), _EXPORTS)

__all__ = sorted(_EXPORTS)
