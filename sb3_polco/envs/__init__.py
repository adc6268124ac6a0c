"""Hazard World and Lavawall: gymnasium envs, the batched VecEnv, and the exact oracle.

The env classes are imported on first use (the VecEnv needs Stable-Baselines3 and so torch; the ids, kinds and
keys do not).
"""

import importlib

from sb3_polco.envs.constraint import KINDS, Constraint, all_keys, parse_key
from sb3_polco.envs.registration import ENV_IDS, kind_of

_EXPORTS = {
    "HazardWorldEnv": "sb3_polco.envs.hazard_world",
    "LavawallEnv": "sb3_polco.envs.lavawall",
    "HazardWorldVecEnv": "sb3_polco.envs.vec_env",
}


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'sb3_polco.envs' has no attribute {name!r}")
    value = getattr(importlib.import_module(_EXPORTS[name]), name)
    globals()[name] = value
    return value


__all__ = [
    "ENV_IDS",
    "KINDS",
    "Constraint",
    "HazardWorldEnv",
    "HazardWorldVecEnv",
    "LavawallEnv",
    "all_keys",
    "kind_of",
    "parse_key",
]
