"""POLCO's policy network and the Constraint Fusion baseline, with the wrapper that carries their running state."""

from sb3_polco.policies.extractors import ConstraintFusionExtractor, PolcoFeaturesExtractor
from sb3_polco.policies.polco_policy import ConstraintFusionPolicy, PolcoPolicy, interpreter_spec, resolve_interpreter
from sb3_polco.policies.polco_vec_env import InterpreterTracker, PolcoVecEnv

CFPolicy = ConstraintFusionPolicy

__all__ = [
    "CFPolicy",
    "ConstraintFusionExtractor",
    "ConstraintFusionPolicy",
    "InterpreterTracker",
    "PolcoFeaturesExtractor",
    "PolcoPolicy",
    "PolcoVecEnv",
    "interpreter_spec",
    "resolve_interpreter",
]
