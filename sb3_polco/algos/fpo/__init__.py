from sb3_polco.algos.fpo.fpo import FPO

__all__ = ["FPO"]
