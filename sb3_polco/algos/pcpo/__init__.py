from sb3_polco.algos.pcpo.pcpo import PCPO
from sb3_polco.algos.pcpo.policies import CnnPolicy, MlpPolicy, MultiInputPolicy

__all__ = ["PCPO", "CnnPolicy", "MlpPolicy", "MultiInputPolicy"]
