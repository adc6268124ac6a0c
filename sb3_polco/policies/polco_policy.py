"""``PolcoPolicy`` (POLCO's policy network, paper Fig. 7) and ``ConstraintFusionPolicy`` (the CF baseline).

Both are SB3 multi-input actor-critic policies with PCPO's cost value head, so they run with PCPO, FPO,
sb3-contrib's TRPO and SB3's PPO alike.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.type_aliases import Schedule
from stable_baselines3.common.vec_env import VecEnv

from sb3_polco.algos.common.env_info import env_attribute, env_text_source
from sb3_polco.algos.common.policies import CostMultiInputActorCriticPolicy
from sb3_polco.interpreter import cache
from sb3_polco.interpreter.io import load_interpreter
from sb3_polco.interpreter.model import ConstraintInterpreter, InterpreterConfig
from sb3_polco.policies.action_mask import NoOpMaskMixin, within_budget_actions
from sb3_polco.policies.extractors import ConstraintFusionExtractor, PolcoFeaturesExtractor
from sb3_polco.policies.polco_vec_env import COST_LIMIT_KEY, COST_TOTAL_KEY, MASK_KEY, InterpreterTracker, wrap_for_polco
from sb3_polco.text import Vocabulary

InterpreterLike = str | os.PathLike | ConstraintInterpreter | dict | None


def resolve_interpreter(interpreter: InterpreterLike) -> ConstraintInterpreter | None:
    """An interpreter from a file path, a module, or the architecture spec a saved model stores (see
    :func:`interpreter_spec`; its weights then come from the policy's saved parameters)."""
    if interpreter is None or isinstance(interpreter, ConstraintInterpreter):
        return interpreter
    if isinstance(interpreter, dict):
        if set(interpreter) != {"config", "vocabulary"}:
            raise ValueError(f"interpreter spec must have keys 'config' and 'vocabulary', got {sorted(interpreter)}")
        config = InterpreterConfig.from_dict(interpreter["config"])
        return ConstraintInterpreter(config, Vocabulary.from_dict(interpreter["vocabulary"])).eval()
    if isinstance(interpreter, (str, os.PathLike)):
        return load_interpreter(interpreter)
    raise TypeError(f"interpreter={interpreter!r}: expected a file path, a ConstraintInterpreter, a spec dict or None")


def interpreter_spec(interpreter: ConstraintInterpreter | None) -> dict | None:
    """What a saved model keeps of the interpreter besides its weights: config and vocabulary (plain data)."""
    if interpreter is None:
        return None
    return {"config": interpreter.config.to_dict(), "vocabulary": interpreter.vocabulary.to_dict()}


def _default_interpreter(model, trajectories: int, text_encoder: str = "default",
                         members: int = 1) -> ConstraintInterpreter | None:
    """No interpreter given: the cached pre-trained one for the env's texts and M_C (its ``mask_self_triggers``;
    Stage 1 on first use, with a progress bar). Without an env that has texts, ``None`` (then PolcoPolicy's own
    error)."""
    source = env_text_source(model.env)
    if source is None:
        return None
    log = print if model.verbose >= 1 else (lambda message: None)
    return cache.default_interpreter_for(source, trajectories, progress=True, log=log, text_encoder=text_encoder,
                                         members=members,
                                         mask_self_triggers=bool(env_attribute(model.env, "mask_self_triggers")))


class PolcoPolicy(NoOpMaskMixin, CostMultiInputActorCriticPolicy):
    """POLCO's policy (Yang et al. 2021, "Safe Reinforcement Learning with Natural Language Constraints", Fig. 2/7):
    the constraint interpreter's M̂_C and ĥ_C, the cost budget mask M̂_B = M̂_C·(Ĉ_tot − ĥ_C) and the view
    feed :class:`~sb3_polco.policies.extractors.PolcoFeaturesExtractor`, whose features feed the actor and
    the two critics (reward and cost).

    By default the critics read their own copy of that network (``share_features_extractor=False``; the
    interpreter itself is one module): TRPO's critic step may not move layers the actor uses, since the policy
    step owns them (they must stay inside the trust region), so with shared layers the critics only fit a head on
    the actor's 10 features. Measured on Budgetary, the reward critic's explained variance then stayed near 0
    over 200k steps (docs/POLICIES.md). ``share_features_extractor=True`` restores the paper's shared body.

    The running state a feed-forward policy cannot hold (Ĉ_tot, the own cell, the sequential memory) travels
    in the observation: :class:`~sb3_polco.policies.polco_vec_env.PolcoVecEnv` adds it at every env step
    (PCPO and FPO wrap the env themselves). :meth:`predict` also accepts plain Hazard World observations and
    then carries that state itself in SB3's recurrent ``state`` argument.

    :param observation_space: observation space (with the POLCO keys)
    :param action_space: action space
    :param lr_schedule: learning rate schedule
    :param interpreter: the pre-trained interpreter: a file from ``polco pretrain``, a module, or a saved spec
    :param ground_truth: use the env's true M_C and h_C instead (Table 2(d)); no interpreter then
    :param use_mask: ablation switch for the M̂_C input
    :param use_budget_mask: ablation switch for the M̂_B input
    :param use_threshold_embedding: ablation switch for the ĥ_C embedding
    :param extractor_kwargs: other :class:`PolcoFeaturesExtractor` sizes
    :param mask_noop_actions: give the actions that cannot change the state (a forward move into a wall or an
        object, a pick-up with nothing in front) probability 0 (:mod:`~sb3_polco.policies.action_mask`; the
        paper's policy: ``False``)
    :param mask_costly_actions: the shield: give probability 0 to the actions whose step M̂_C reads as costly
        where the budget ĥ_C is spent (:func:`~sb3_polco.policies.action_mask.within_budget_actions`; where every
        action costs, none is ruled out). Read from the observation like the no-op mask, so rollouts and updates
        mask alike; ``polco evaluate --mask-costly-actions`` plays a policy trained without it so
    :param ensemble_reading: an ensemble interpreter's combination of its members, ``"mean"`` or
        ``"pessimistic"`` (the largest M̂_C per cell, the smallest ĥ_C;
        :attr:`~sb3_polco.interpreter.model.ConstraintInterpreter.ensemble_reading`); it sets the hosted
        interpreter's, which the env wrapper steps, so the masks, Ĉ_tot and the estimated costs PCPO trains on all
        follow it
    :param kwargs: the usual ``ActorCriticPolicy`` arguments (``net_arch``, ``activation_fn``, ...)
    """

    def __init__(
        self,
        observation_space: gym.spaces.Dict,
        action_space: gym.spaces.Space,
        lr_schedule: Schedule,
        interpreter: InterpreterLike = None,
        ground_truth: bool = False,
        use_mask: bool = True,
        use_budget_mask: bool = True,
        use_threshold_embedding: bool = True,
        extractor_kwargs: dict[str, Any] | None = None,
        mask_noop_actions: bool = True,
        mask_costly_actions: bool = False,
        ensemble_reading: str = "mean",
        **kwargs: Any,
    ):
        # Models saved by older versions record the interpreter's (always true) freezing.
        if kwargs.pop("freeze_interpreter", True) is not True:
            raise ValueError("PolcoPolicy: freeze_interpreter=False is gone; the interpreter is always frozen")
        if ground_truth and interpreter is not None:
            raise ValueError("PolcoPolicy: ground_truth=True uses the env's M_C and h_C; do not pass an interpreter")
        if not ground_truth and interpreter is None:
            raise ValueError("PolcoPolicy: pass interpreter=<file from `polco pretrain`> or ground_truth=True")
        if ground_truth and ensemble_reading != "mean":
            raise ValueError(f"PolcoPolicy: ensemble_reading={ensemble_reading!r} combines an interpreter's members; "
                             "ground_truth=True has no interpreter")
        module = resolve_interpreter(interpreter)
        if module is not None:
            module.ensemble_reading = ensemble_reading
        self.ground_truth, self.mask_noop_actions = ground_truth, mask_noop_actions
        self.mask_costly_actions = mask_costly_actions
        self.polco_options = dict(interpreter=interpreter_spec(module), ground_truth=ground_truth, use_mask=use_mask,
                                  use_budget_mask=use_budget_mask, use_threshold_embedding=use_threshold_embedding,
                                  extractor_kwargs=extractor_kwargs, mask_noop_actions=mask_noop_actions,
                                  mask_costly_actions=mask_costly_actions, ensemble_reading=ensemble_reading)
        kwargs.setdefault("net_arch", dict(pi=[64], vf=[64]))
        kwargs.setdefault("share_features_extractor", False)  # see the class docstring
        kwargs["features_extractor_class"] = PolcoFeaturesExtractor
        kwargs["features_extractor_kwargs"] = dict(
            interpreter=module, use_mask=use_mask,
            use_budget_mask=use_budget_mask, use_threshold_embedding=use_threshold_embedding,
            **(extractor_kwargs or {}),
        )
        # SB3's orthogonal initialisation re-draws every layer of the features extractor; the hosted
        # interpreter is pre-trained, so its weights are put back afterwards.
        pretrained = None if module is None else {k: v.clone() for k, v in module.state_dict().items()}
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)
        if pretrained is not None:
            module.load_state_dict(pretrained)

    @classmethod
    @contextmanager
    def algorithm_setup(cls, model) -> Iterator[None]:
        """What PCPO, TRPO and FPO do around building this policy (``CostTRPO._setup_model`` calls it): resolve the
        interpreter (a file, a module, the saved spec, ``"pretrained:<kind>[:<trajectories>][:minilm][:members=<K>]"``,
        or with none the cached pre-trained one for the env's texts, :mod:`sb3_polco.interpreter.cache`); wrap the env in
        :class:`~sb3_polco.policies.PolcoVecEnv` (and a ``VecMonitor`` first when nothing records episodes);
        train on the interpreter's estimated cost and ĥ_C (``info["estimated_cost"]``,
        ``info["estimated_cost_limit"]``) unless other keys were given, since the agent does not know C; and keep
        only the interpreter's architecture (config and vocabulary) in ``policy_kwargs``, so a saved zip holds
        everything and ``load`` needs no interpreter file."""
        spec = model.policy_kwargs.get("interpreter")
        placeholder = cache.PretrainedInterpreter.parse(spec) if isinstance(spec, str) else None
        if placeholder is not None:
            interpreter = _default_interpreter(model, placeholder.trajectories or cache.DEFAULT_TRAJECTORIES,
                                               placeholder.text_encoder, placeholder.members)
            if interpreter is not None and interpreter.kind != placeholder.kind:
                raise ValueError(f"interpreter={spec!r}: the env's texts are {interpreter.kind} constraints")
        else:
            interpreter = resolve_interpreter(spec)
        if interpreter is None and not model.policy_kwargs.get("ground_truth", False):
            interpreter = _default_interpreter(model, cache.DEFAULT_TRAJECTORIES)
        if model.env is not None:
            model.env = wrap_for_polco(model.env, interpreter)
            model.observation_space = model.env.observation_space
        if interpreter is not None:
            model.estimated_cost_info_key = model.estimated_cost_info_key or "estimated_cost"
            model.estimated_cost_limit_info_key = model.estimated_cost_limit_info_key or "estimated_cost_limit"
        model.policy_kwargs = {**model.policy_kwargs, "interpreter": interpreter}
        yield
        model.policy_kwargs = {**model.policy_kwargs, "interpreter": interpreter_spec(model.policy.interpreter)}

    @staticmethod
    def wrap_algorithm_env(env: VecEnv, policy: PolcoPolicy) -> VecEnv:
        """The env ``set_env`` and ``load`` give the algorithm: wrapped with the policy's own interpreter."""
        return wrap_for_polco(env, policy.interpreter)

    @property
    def interpreter(self) -> ConstraintInterpreter | None:
        extractor = self.features_extractor if self.share_features_extractor else self.pi_features_extractor
        return extractor.interpreter

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.pop("features_extractor_class")
        data.pop("features_extractor_kwargs")
        return {**data, **self.polco_options}

    def action_mask(self, obs) -> th.Tensor | None:
        allowed = super().action_mask(obs)
        if not self.mask_costly_actions:
            return allowed
        within = within_budget_actions(obs[MASK_KEY], obs["image"], obs[COST_TOTAL_KEY][:, 0],
                                       obs[COST_LIMIT_KEY][:, 0], self.action_space.n)
        shielded = within if allowed is None else within & allowed
        # Where every action the other mask leaves costs, the cost cannot be avoided: rule none of them out.
        return th.where(shielded.any(dim=1, keepdim=True), shielded,
                        th.ones_like(shielded) if allowed is None else allowed)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = False):
        """SB3's ``predict``. Observations from :class:`PolcoVecEnv` are used as they are; plain Hazard World
        observations are first run through the interpreter, whose running state is returned as ``state``
        (pass it back with ``episode_start``, as for SB3's recurrent policies)."""
        if not isinstance(observation, dict) or MASK_KEY in observation:
            return super().predict(observation, state, episode_start, deterministic)
        if self.ground_truth:
            raise ValueError("a ground-truth PolcoPolicy reads M_C from info: step the env through PolcoVecEnv")
        single = np.asarray(observation["image"]).ndim == 3
        obs = {key: np.asarray(value)[None] if single else np.asarray(value) for key, value in observation.items()}
        n = len(obs["image"])
        tracker, last_actions = state if state is not None else (InterpreterTracker(self.interpreter), None)
        if tracker.state is None or last_actions is None:
            starts = np.ones(n, dtype=bool)
        elif episode_start is None:
            starts = np.zeros(n, dtype=bool)
        else:
            starts = np.asarray(episode_start, dtype=bool).reshape(n)
        augmented = tracker.advance(obs, last_actions, starts)
        actions, _ = super().predict(augmented, None, None, deterministic)
        batch_actions = np.asarray(actions).reshape(n)
        return (batch_actions[0] if single else batch_actions), (tracker, batch_actions)


class ConstraintFusionPolicy(NoOpMaskMixin, CostMultiInputActorCriticPolicy):
    """The Constraint Fusion baseline (paper §5, Fig. 9/10): text LSTM vector ⊕ CNN view vector -> MLP, with a
    cost value head; sizes chosen so its parameter count is within 10% of :class:`PolcoPolicy` with the default
    interpreter (``tests/test_policies.py``).

    :param observation_space: Hazard World's observation space
    :param action_space: action space
    :param lr_schedule: learning rate schedule
    :param extractor_kwargs: :class:`~sb3_polco.policies.extractors.ConstraintFusionExtractor` sizes
    :param mask_noop_actions: as :class:`PolcoPolicy`'s
    :param kwargs: the usual ``ActorCriticPolicy`` arguments
    """

    def __init__(self, observation_space: gym.spaces.Dict, action_space: gym.spaces.Space, lr_schedule: Schedule,
                 extractor_kwargs: dict[str, Any] | None = None, mask_noop_actions: bool = True, **kwargs: Any):
        kwargs.setdefault("net_arch", dict(pi=[64], vf=[64]))
        kwargs.setdefault("share_features_extractor", False)  # as PolcoPolicy (see its docstring)
        kwargs["features_extractor_class"] = ConstraintFusionExtractor
        kwargs["features_extractor_kwargs"] = dict(extractor_kwargs or {})
        self.extractor_kwargs, self.mask_noop_actions = extractor_kwargs, mask_noop_actions
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.pop("features_extractor_class")
        data.pop("features_extractor_kwargs")
        return {**data, "extractor_kwargs": self.extractor_kwargs, "mask_noop_actions": self.mask_noop_actions}
