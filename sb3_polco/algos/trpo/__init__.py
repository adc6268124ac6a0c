from sb3_polco.algos.trpo.trpo import TRPO

__all__ = ["TRPO"]
