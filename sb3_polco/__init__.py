"""sb3_polco: safe reinforcement learning with natural-language constraints for Stable-Baselines3.

Importing the package registers the Hazard World environments with gymnasium; the policy names ``"PolcoPolicy"``
and ``"CFPolicy"`` are known to PCPO, FPO and TRPO (:class:`~sb3_polco.algos.common.policies.PolicyAliases`). The
names below are imported on first use, so that ``import sb3_polco`` (and ``polco --help``) does not load torch.
"""

from sb3_polco.lazy import lazy_exports
from sb3_polco.runtime import prepare_openmp

prepare_openmp()  # before torch starts its OpenMP runtime (sb3_polco/runtime.py)

from sb3_polco.envs.registration import register_envs  # noqa: E402
from sb3_polco.version import __version__  # noqa: E402

register_envs()

#: public name -> the module that defines it
_EXPORTS = {
    "FPO": "sb3_polco.algos",
    "PCPO": "sb3_polco.algos",
    "TRPO": "sb3_polco.algos",
    "CostEvalCallback": "sb3_polco.algos",
    "CostInfoWrapper": "sb3_polco.algos",
    "CostLoggerCallback": "sb3_polco.algos",
    "CostMonitor": "sb3_polco.algos",
    "evaluate_policy_with_costs": "sb3_polco.algos",
    "policy_aliases": "sb3_polco.algos",
    "HazardWorldEnv": "sb3_polco.envs",
    "HazardWorldVecEnv": "sb3_polco.envs",
    "LavawallEnv": "sb3_polco.envs",
    "CFPolicy": "sb3_polco.policies",
    "ConstraintFusionPolicy": "sb3_polco.policies",
    "PolcoPolicy": "sb3_polco.policies",
    "PolcoVecEnv": "sb3_polco.policies",
    "default_hyperparameters": "sb3_polco.algos.defaults",
}


__getattr__, __dir__ = lazy_exports(__name__, globals(), _EXPORTS)



__all__ = [*sorted(_EXPORTS), "__version__"]
