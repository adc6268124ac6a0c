"""Lets PCPO, FPO and TRPO take ``"PolcoPolicy"`` like any other policy: ``PCPO("PolcoPolicy", env).learn()``.

POLCO's policy needs the interpreter's running state in its observations (see
:mod:`sb3_polco.policies.polco_vec_env`). With a :class:`~sb3_polco.policies.PolcoPolicy`, the algorithm:

- wraps the env in :class:`~sb3_polco.policies.PolcoVecEnv` (and in a ``VecMonitor`` first when nothing
  records episode statistics), with the interpreter the policy hosts (one module, shared);
- trains on the interpreter's estimated cost and ĥ_C (``info["estimated_cost"]``,
  ``info["estimated_cost_limit"]``) unless other keys were given: the agent does not know C (SPEC §5);
  the true cost is still logged as ``rollout/ep_cost_mean``;
- keeps only the interpreter's architecture (config and vocabulary) in ``policy_kwargs``, so a saved zip
  holds everything and ``load`` needs no interpreter file; ``load(path, env=raw_env)`` and ``set_env``
  wrap a raw env again.
"""

from __future__ import annotations

import pickle
import zipfile
from typing import Any

from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import VecEnv, VecMonitor, is_vecenv_wrapped


def is_polco_policy(policy_class) -> bool:
    """Whether an algorithm's policy class is a PolcoPolicy (which needs PolcoVecEnv observations)."""
    from sb3_polco.policies.polco_policy import PolcoPolicy

    return isinstance(policy_class, type) and issubclass(policy_class, PolcoPolicy)


def wrap_for_polco(env: VecEnv, interpreter) -> VecEnv:
    """``env`` as PolcoPolicy needs it (unchanged if it already is)."""
    from sb3_polco.policies.polco_vec_env import PolcoVecEnv

    if is_vecenv_wrapped(env, PolcoVecEnv):
        return env
    if not is_vecenv_wrapped(env, VecMonitor) and not any(env.env_is_wrapped(Monitor)):
        env = VecMonitor(env)
    return PolcoVecEnv(env, interpreter)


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


class PolcoSupportMixin:
    """Mixin for :class:`~sb3_polco.algos.common.cost_trpo.CostTRPO` (before the SB3 base in the MRO)."""

    policy_class: type
    policy_kwargs: dict[str, Any]
    env: VecEnv | None

    def _setup_model(self) -> None:
        if not is_polco_policy(self.policy_class):
            super()._setup_model()
            return
        from sb3_polco.interpreter import cache
        from sb3_polco.policies.polco_policy import interpreter_spec, resolve_interpreter
        from sb3_polco.zoo_config import PretrainedInterpreter

        spec = self.policy_kwargs.get("interpreter")
        placeholder = PretrainedInterpreter.parse(spec) if isinstance(spec, str) else None
        if placeholder is not None:  # "pretrained:<kind>[:<trajectories>]", as in the zoo configs
            interpreter = self._default_interpreter(placeholder.trajectories or cache.DEFAULT_TRAJECTORIES)
            if interpreter is not None and interpreter.kind != placeholder.kind:
                raise ValueError(f"interpreter={spec!r}: the env's texts are {interpreter.kind} constraints")
        else:
            interpreter = resolve_interpreter(spec)
        if interpreter is None and not self.policy_kwargs.get("ground_truth", False):
            interpreter = self._default_interpreter(cache.DEFAULT_TRAJECTORIES)
        if self.env is not None:
            self.env = wrap_for_polco(self.env, interpreter)
            self.observation_space = self.env.observation_space
        if interpreter is not None:
            # POLCO trains on what the interpreter estimates, not on the env's cost.
            self.estimated_cost_info_key = self.estimated_cost_info_key or "estimated_cost"
            self.estimated_cost_limit_info_key = self.estimated_cost_limit_info_key or "estimated_cost_limit"
        self.policy_kwargs = {**self.policy_kwargs, "interpreter": interpreter}
        super()._setup_model()
        self.policy_kwargs = {**self.policy_kwargs, "interpreter": interpreter_spec(self.policy.interpreter)}

    def _default_interpreter(self, trajectories: int):
        """No interpreter given: the cached pre-trained one for the env's texts (Stage 1 on first use, with a
        progress bar; :mod:`sb3_polco.interpreter.cache`). Without an env that has texts, PolcoPolicy's own error."""
        from sb3_polco.interpreter.cache import default_interpreter_for

        source = env_text_source(self.env)
        if source is None:
            return None
        log = print if self.verbose >= 1 else (lambda message: None)
        return default_interpreter_for(source, trajectories, progress=True, log=log)

    def set_env(self, env, force_reset: bool = True) -> None:
        if is_polco_policy(self.policy_class):
            env = wrap_for_polco(self._wrap_env(env, self.verbose), self.policy.interpreter)
        super().set_env(env, force_reset)

    @classmethod
    def load(cls, path, env=None, device="auto", custom_objects=None, print_system_info=False, force_reset=True,
             unsafe_pickle: bool = False, **kwargs):
        """SB3's ``load``, opening the file without running code from it; a raw env is wrapped for a PolcoPolicy
        (its observation space lacks the POLCO keys).

        :param unsafe_pickle: unpickle the file's serialized entries with cloudpickle as SB3 does, which runs
            whatever code the file asks for: only for a file you trust that the safe loader refuses
            (:mod:`sb3_polco.algos.common.safe_load`)
        :raises UnsafeModelError: the file asks to run something while being opened
        :raises ValueError: not a model of this algorithm, or a damaged file (the message names it)
        """
        from sb3_polco.algos.common.safe_load import decode_serialized_entries

        if env is not None:
            env = cls._wrap_env(env, verbose=0)
            kwargs["n_envs"] = env.num_envs  # sizes the rollout buffer, as SB3's load does for its env
        custom_objects = dict(custom_objects or {})
        if not unsafe_pickle:
            # Every serialized entry given as a custom object: SB3 then calls cloudpickle.loads on none of them.
            custom_objects = {**decode_serialized_entries(path, skip=set(custom_objects)), **custom_objects}
        try:
            model = super().load(path, env=None, device=device, custom_objects=custom_objects,
                                 print_system_info=print_system_info, force_reset=force_reset, **kwargs)
        except (RuntimeError, EOFError, KeyError, pickle.UnpicklingError, zipfile.BadZipFile) as error:
            # A damaged weights entry, or weights of another architecture: one line, not a torch traceback.
            reason = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
            raise ValueError(f"{path} cannot be loaded as a {cls.__name__} model: {reason}") from error
        saved = getattr(model, "algorithm_name", cls.__name__)  # models saved before the name was kept lack it
        if saved != cls.__name__:
            raise ValueError(f"{path} holds a {saved} model, not {cls.__name__}: load it with {saved}.load")
        if env is not None:
            model.set_env(env, force_reset=force_reset)
        return model
