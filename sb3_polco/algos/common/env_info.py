"""What an algorithm reads off its env besides the spaces: a Hazard World env's constraint kind and text source."""

from stable_baselines3.common.vec_env import VecEnv


def env_attribute(env, name: str):
    """An attribute of a Hazard World env (``kind``, ``sampler``, ...), or ``None``: from the env itself (a
    ``HazardWorldVecEnv``, through VecEnv wrappers) or from its first sub-env (a ``DummyVecEnv`` / ``SubprocVecEnv``
    of ``HazardWorldEnv``). ``has_attr`` is asked first: a SubprocVecEnv worker asked for a missing attribute dies."""
    if env is None:
        return None
    value = getattr(env, name, None)
    if value is None and isinstance(env, VecEnv) and env.has_attr(name):
        value = env.get_attr(name, indices=[0])[0]
    return value


def env_text_source(env):
    """The text source of a Hazard World env (``None`` for other envs)."""
    return getattr(env_attribute(env, "sampler"), "source", None)
