"""Hazard World and Lavawall: gymnasium envs, the batched VecEnv, and the exact oracle."""

from sb3_polco.envs.constraint import KINDS, Constraint, all_keys, parse_key
from sb3_polco.envs.hazard_world import HazardWorldEnv
from sb3_polco.envs.lavawall import LavawallEnv
from sb3_polco.envs.registration import ENV_IDS, kind_of
from sb3_polco.envs.vec_env import HazardWorldVecEnv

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
