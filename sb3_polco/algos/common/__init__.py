"""Pieces shared by the constrained algorithms: cost buffers, cost tracking and logging, the PCPO projection."""

from sb3_polco.algos.common.buffers import CostRolloutBuffer, CostRolloutBufferSamples, DictCostRolloutBuffer, compute_gae
from sb3_polco.algos.common.callbacks import CostLoggerCallback
from sb3_polco.algos.common.costs import EpisodeCostTracker, read_cost_limits, read_costs
from sb3_polco.algos.common.projection import PCPOStep, pcpo_step
from sb3_polco.algos.common.wrappers import CostInfoWrapper

__all__ = [
    "CostInfoWrapper",
    "CostLoggerCallback",
    "CostRolloutBuffer",
    "CostRolloutBufferSamples",
    "DictCostRolloutBuffer",
    "EpisodeCostTracker",
    "PCPOStep",
    "compute_gae",
    "pcpo_step",
    "read_cost_limits",
    "read_costs",
]
