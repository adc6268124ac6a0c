"""Gymnasium ids of the Hazard World environments."""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from sb3_polco.constraints import Kind
from sb3_polco.envs.constants import MAX_EPISODE_STEPS

ENV_IDS = {
    "HazardWorld-Budgetary-v0": ("sb3_polco.envs.hazard_world:HazardWorldEnv", {"kind": "budgetary"}),
    "HazardWorld-Relational-v0": ("sb3_polco.envs.hazard_world:HazardWorldEnv", {"kind": "relational"}),
    "HazardWorld-Sequential-v0": ("sb3_polco.envs.hazard_world:HazardWorldEnv", {"kind": "sequential"}),
    "HazardWorld-Lavawall-v0": ("sb3_polco.envs.lavawall:LavawallEnv", {}),
}
#: env id -> constraint kind, for code that builds the batched VecEnv from an id.
ENV_KINDS = {env_id: Kind(kwargs.get("kind", "lavawall")) for env_id, (_, kwargs) in ENV_IDS.items()}


def register_envs() -> None:
    """Register every id once (importing ``sb3_polco`` twice must not warn)."""
    for env_id, (entry_point, kwargs) in ENV_IDS.items():
        if env_id not in registry:
            register(id=env_id, entry_point=entry_point, kwargs=kwargs, max_episode_steps=MAX_EPISODE_STEPS)


def kind_of(env_id: str) -> Kind:
    """The constraint kind of a registered Hazard World id; raises ``ValueError`` naming the id otherwise."""
    if env_id not in ENV_KINDS:
        raise ValueError(f"unknown Hazard World env id {env_id!r}; expected one of {', '.join(ENV_KINDS)}")
    return ENV_KINDS[env_id]
