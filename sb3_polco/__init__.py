"""sb3_polco: safe reinforcement learning with natural-language constraints for Stable-Baselines3.

Importing the package registers the Hazard World environments with gymnasium and the policy names
``"PolcoPolicy"`` and ``"CFPolicy"`` with PCPO, FPO and TRPO.
"""

from sb3_polco.runtime import prepare_openmp

prepare_openmp()  # before torch starts its OpenMP runtime (sb3_polco/runtime.py)

from sb3_polco.algos import (  # noqa: E402
    FPO,
    PCPO,
    TRPO,
    CostEvalCallback,
    CostInfoWrapper,
    CostLoggerCallback,
    CostMonitor,
    evaluate_policy_with_costs,
    policy_aliases,
)
from sb3_polco.envs import HazardWorldEnv, HazardWorldVecEnv, LavawallEnv  # noqa: E402
from sb3_polco.envs.registration import register_envs  # noqa: E402
from sb3_polco.policies import CFPolicy, ConstraintFusionPolicy, PolcoPolicy, PolcoVecEnv  # noqa: E402
from sb3_polco.training import default_hyperparameters  # noqa: E402
from sb3_polco.version import __version__  # noqa: E402

register_envs()
policy_aliases.setdefault("PolcoPolicy", PolcoPolicy)
policy_aliases.setdefault("CFPolicy", ConstraintFusionPolicy)

__all__ = [
    "FPO",
    "PCPO",
    "TRPO",
    "CFPolicy",
    "ConstraintFusionPolicy",
    "CostEvalCallback",
    "CostInfoWrapper",
    "CostLoggerCallback",
    "CostMonitor",
    "HazardWorldEnv",
    "HazardWorldVecEnv",
    "LavawallEnv",
    "PolcoPolicy",
    "PolcoVecEnv",
    "__version__",
    "default_hyperparameters",
    "evaluate_policy_with_costs",
]
