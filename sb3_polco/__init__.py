"""sb3_polco: safe reinforcement learning with natural-language constraints for Stable-Baselines3.

Importing the package registers the Hazard World environments with gymnasium.
"""

from sb3_polco.envs.registration import register_envs

__version__ = "0.1.0"

register_envs()

__all__ = ["__version__"]
