"""Hazard World and Lavawall: gymnasium envs, the batched VecEnv, and the exact oracle.

The env classes are imported on first use (the VecEnv needs Stable-Baselines3 and so torch; the ids, kinds and
keys do not).
"""

from sb3_polco.constraints import KINDS, Constraint, Kind, all_keys, parse_key
from sb3_polco.envs.registration import ENV_IDS, kind_of
from sb3_polco.lazy import lazy_exports

_EXPORTS = {
    "HazardWorldEnv": "sb3_polco.envs.hazard_world",
    "LavawallEnv": "sb3_polco.envs.lavawall",
    "HazardWorldVecEnv": "sb3_polco.envs.vec_env",
}


__getattr__, __dir__ = lazy_exports(__name__, globals(), _EXPORTS)


__all__ = [
    "ENV_IDS",
    "KINDS",
    "Constraint",
    "HazardWorldEnv",
    "HazardWorldVecEnv",
    "Kind",
    "LavawallEnv",
    "all_keys",
    "kind_of",
    "parse_key",
]
