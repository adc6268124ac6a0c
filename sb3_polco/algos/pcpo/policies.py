"""Policies for PCPO (and FPO): SB3's actor-critic policies with a cost value head ``cost_value_net``.

``policy_aliases`` is the name -> class table of PCPO and FPO; other parts register their policies in it, e.g.
``policy_aliases["PolcoPolicy"] = PolcoPolicy``. The classes live in :mod:`sb3_polco.algos.common.policies`.
"""

from sb3_polco.algos.common.policies import (
    CostActorCriticCnnPolicy,
    CostActorCriticPolicy,
    CostMultiInputActorCriticPolicy,
    CostValueMixin,
    policy_aliases,
)

MlpPolicy = CostActorCriticPolicy
CnnPolicy = CostActorCriticCnnPolicy
MultiInputPolicy = CostMultiInputActorCriticPolicy

__all__ = [
    "CnnPolicy",
    "CostActorCriticCnnPolicy",
    "CostActorCriticPolicy",
    "CostMultiInputActorCriticPolicy",
    "CostValueMixin",
    "MlpPolicy",
    "MultiInputPolicy",
    "policy_aliases",
]
