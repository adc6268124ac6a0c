"""The cost-aware TRPO at the root of the algorithm family: costs, cost critic and cost GAE, and the one update.

:class:`CostTRPO` collects costs beside the rewards and owns ``train``. Its subclasses are siblings that differ
only where the algorithms differ: :class:`~sb3_polco.PCPO` projects the reward step onto the cost constraint,
:class:`~sb3_polco.TRPO` takes the reward step as it is, :class:`~sb3_polco.FPO` takes it on a penalised reward.
They list only their own constructor arguments; the shared ones pass through once (``**kwargs``), and
:meth:`CostTRPO.__init_subclass__` gives each subclass the full signature and ``:param:`` list.
"""

import copy
import inspect
import pickle
import zipfile
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from contextlib import nullcontext
from functools import partial
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from sb3_contrib import TRPO
from sb3_contrib.common.utils import conjugate_gradient_solver
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.distributions import kl_divergence
from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import explained_variance, obs_as_tensor
from stable_baselines3.common.vec_env import VecEnv
from torch import nn
from torch.nn import functional as F
from torch.nn.utils import parameters_to_vector, vector_to_parameters

from sb3_polco.algos.common.buffers import (
    CHUNK_SIZE,
    CostBufferMixin,
    CostRolloutBuffer,
    CostRolloutBufferSamples,
    DictCostRolloutBuffer,
    index_observations,
)
from sb3_polco.algos.common.costs import (
    EpisodeCostTracker,
    NonFiniteError,
    check_finite,
    read_cost_limits,
    read_costs,
    read_info_values,
)
from sb3_polco.algos.common.env_info import env_attribute, env_text_source
from sb3_polco.algos.common.fisher import categorical_fisher_product, has_closed_form
from sb3_polco.algos.common.policies import policy_aliases
from sb3_polco.algos.common.projection import PCPOStep, pcpo_step
from sb3_polco.algos.common.surrogates import Surrogates, every_kth, flat_gradient, policy_chunks

SelfCostTRPO = TypeVar("SelfCostTRPO", bound="CostTRPO")

#: The ``:param:`` lines of the arguments every algorithm of the family takes, appended to each subclass's docstring.
SHARED_PARAMETERS = """
    :param policy: the policy model to use (MlpPolicy, CnnPolicy, MultiInputPolicy, PolcoPolicy, CFPolicy, or a
        :class:`~sb3_polco.algos.pcpo.policies.CostActorCriticPolicy` subclass)
    :param env: the environment to learn from (if registered in Gym, can be str)
    :param learning_rate: learning rate of the critics (reward and cost), can be a schedule
    :param n_steps: number of steps to run for each environment per update
    :param batch_size: minibatch size for the critic updates
    :param gamma: discount factor for rewards
    :param cg_max_steps: maximum number of conjugate gradient steps per linear solve
    :param cg_damping: damping added to the Fisher-vector products
    :param line_search_shrinking_factor: step-size reduction factor of the backtracking line search
    :param line_search_max_iter: maximum number of line-search iterations
    :param n_critic_updates: number of critic epochs per policy update
    :param gae_lambda: GAE λ for reward advantages
    :param use_sde: whether to use generalized State Dependent Exploration
    :param sde_sample_freq: sample a new noise matrix every n steps when using gSDE
    :param rollout_buffer_class: rollout buffer class (a cost buffer; ``None``: chosen from the observation space)
    :param rollout_buffer_kwargs: keyword arguments for the rollout buffer
    :param normalize_advantage: whether to normalize the reward advantages
    :param target_kl: trust region δ (max KL of the reward step)
    :param sub_sampling_factor: sub-sample the batch for the policy step (not the critics) to make it faster
    :param fisher_sub_sampling_factor: average the Fisher matrix over every k-th state of the (sub-sampled) policy
        batch only; the gradients and the line search keep the whole policy batch
    :param cost_limit: per-episode cost limit h, or ``None`` to read each episode's limit from
        ``info[cost_limit_info_key]`` (Hazard World: h_C changes per episode)
    :param cost_gamma: discount factor γ_C for costs (paper: 1.0, undiscounted episode cost)
    :param cost_gae_lambda: GAE λ_C for cost advantages (paper: 0.9)
    :param cost_info_key: info key of the per-step cost
    :param cost_limit_info_key: info key of the per-episode cost limit
    :param estimated_cost_info_key: if set, the update trains on ``info[estimated_cost_info_key]`` instead of the
        true cost (e.g. ``"estimated_cost"``, where POLCO's env wrapper puts the interpreter's estimate)
    :param estimated_cost_limit_info_key: if set, ``b`` uses ``info[estimated_cost_limit_info_key]`` as the limit
    :param stats_window_size: number of episodes the rollout metrics average over
    :param tensorboard_log: the log location for tensorboard (if None, no logging)
    :param policy_kwargs: additional arguments to be passed to the policy on creation
    :param verbose: the verbosity level: 0 no output, 1 info, 2 debug
    :param seed: seed for the pseudo random generators
    :param device: device (cpu, cuda, ...) on which the code should be run
    :param _init_setup_model: whether or not to build the network at the creation of the instance
"""


def _merged_signature(cls: type) -> inspect.Signature | None:
    """The signature of ``cls.__init__`` with its ``**kwargs`` replaced by the parent's arguments (``None`` when
    ``cls.__init__`` takes no ``**kwargs``): the positional arguments, then the keyword-only ones (own first)."""
    own = inspect.signature(cls.__dict__["__init__"])
    if not any(p.kind is p.VAR_KEYWORD for p in own.parameters.values()):
        return None
    parent = inspect.signature(super(cls, cls).__init__).parameters
    taken = {name for name, p in own.parameters.items() if p.kind is not p.VAR_KEYWORD}
    inherited = [p for name, p in parent.items() if name not in taken]
    ordered = [p for p in own.parameters.values() if p.kind is p.POSITIONAL_OR_KEYWORD]
    ordered += [p for p in inherited if p.kind is p.POSITIONAL_OR_KEYWORD]
    ordered += [p for p in own.parameters.values() if p.kind is p.KEYWORD_ONLY]
    ordered += [p for p in inherited if p.kind is p.KEYWORD_ONLY]
    return own.replace(parameters=ordered)


#: version of what a saved model means, kept in its data: 2 since the no-op action mask became the default of the
#: Hazard World policies
MODEL_FORMAT = 2
#: the policy arguments whose default changed, with the value models saved before (format 1) were trained with
_FORMAT_1_POLICY_DEFAULTS = {"mask_noop_actions": False}


def _restore_older_policy_defaults(model, saved_format: int) -> None:
    """A model saved before a policy default changed acts as it was trained: the old value is set on the loaded
    policy (and put in ``policy_kwargs``, so the model keeps it when saved again)."""
    if saved_format >= MODEL_FORMAT:
        return
    for name, value in _FORMAT_1_POLICY_DEFAULTS.items():
        if hasattr(model.policy, name) and name not in model.policy_kwargs:
            setattr(model.policy, name, value)
            model.policy_kwargs = {**model.policy_kwargs, name: value}
            getattr(model.policy, "polco_options", {}).update({name: value})
    model.model_format = MODEL_FORMAT


class CostTRPO(TRPO):
    """
    sb3-contrib's TRPO with costs, and the base of :class:`~sb3_polco.PCPO`, :class:`~sb3_polco.TRPO` and
    :class:`~sb3_polco.FPO`, which differ from it only in the step (:meth:`_step_direction`), the rewards learnt
    from (:meth:`_shape_rewards`) and their own arguments.

    Compared with sb3-contrib's TRPO, each rollout step also

    * reads the cost ``info[cost_info_key]`` and, when ``cost_limit`` is ``None``, the episode's limit
      ``info[cost_limit_info_key]``;
    * passes them through :meth:`_estimate_costs` / :meth:`_estimate_cost_limits` (identity by default; the hook for
      costs estimated by the policy, e.g. POLCO's constraint interpreter), which give the *training* costs;
    * stores the training cost and the cost value ``V_C(s)`` (policy head ``cost_value_net``) in the rollout buffer,
      which computes cost returns and cost GAE with ``cost_gamma`` / ``cost_gae_lambda``;
    * tracks per-env episode costs: the true env costs for ``rollout/ep_cost_*``, the training costs for the
      constraint value ``b``;

    and each update fits the cost critic beside the reward critic and logs ``b``. Unlike ``sb3_contrib.TRPO`` it
    accepts policies with frozen parameters (a pre-trained interpreter) and sub-samples Dict observations.

    A policy class may prepare the algorithm for itself: ``policy_class.algorithm_setup(model)``, a context manager
    around building the policy, and ``policy_class.wrap_algorithm_env(env, policy)``, called by ``set_env`` and
    ``load``. :class:`~sb3_polco.policies.PolcoPolicy` uses them to wrap the env in its
    :class:`~sb3_polco.policies.PolcoVecEnv` and to train on the interpreter's estimated costs.

    Arguments: :data:`SHARED_PARAMETERS` (appended to this docstring and to each subclass's).
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = policy_aliases
    #: whether the step is projected onto the cost constraint (PCPO); if not, the cost gradient is not computed
    constrained: ClassVar[bool] = False
    #: what ``b`` measures: PCPO's ``constraint`` and ``cost_limit_margin`` (the unprojected siblings log the mean)
    constraint: str = "mean"
    cost_limit_margin: float = 0.0

    def __init_subclass__(cls, **kwargs: Any) -> None:
        """A subclass whose ``__init__`` passes ``**kwargs`` on gets the full signature (for ``inspect``, the zoo
        config checks, ``help``), and its docstring gets the shared ``:param:`` lines."""
        super().__init_subclass__(**kwargs)
        if "__init__" in cls.__dict__:
            signature = _merged_signature(cls)
            if signature is not None:
                cls.__init__.__signature__ = signature
        if cls.__doc__ and ":param policy:" not in cls.__doc__:
            cls.__doc__ = cls.__doc__.rstrip() + "\n" + SHARED_PARAMETERS

    def __init__(
        self,
        policy: str | type[ActorCriticPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 1e-3,
        n_steps: int = 2048,
        batch_size: int = 128,
        gamma: float = 0.99,
        cg_max_steps: int = 15,
        cg_damping: float = 0.1,
        line_search_shrinking_factor: float = 0.8,
        line_search_max_iter: int = 10,
        n_critic_updates: int = 10,
        gae_lambda: float = 0.95,
        use_sde: bool = False,
        sde_sample_freq: int = -1,
        rollout_buffer_class: type[RolloutBuffer] | None = None,
        rollout_buffer_kwargs: dict[str, Any] | None = None,
        normalize_advantage: bool = True,
        target_kl: float = 0.01,
        sub_sampling_factor: int = 1,
        fisher_sub_sampling_factor: int = 1,
        cost_limit: float | None = None,
        cost_gamma: float = 1.0,
        cost_gae_lambda: float = 0.9,
        cost_info_key: str = "cost",
        cost_limit_info_key: str = "cost_limit",
        estimated_cost_info_key: str | None = None,
        estimated_cost_limit_info_key: str | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ):
        if not isinstance(fisher_sub_sampling_factor, int) or fisher_sub_sampling_factor < 1:
            raise ValueError(f"fisher_sub_sampling_factor must be a positive integer, got {fisher_sub_sampling_factor!r}")
        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            n_steps=n_steps,
            batch_size=batch_size,
            gamma=gamma,
            cg_max_steps=cg_max_steps,
            cg_damping=cg_damping,
            line_search_shrinking_factor=line_search_shrinking_factor,
            line_search_max_iter=line_search_max_iter,
            n_critic_updates=n_critic_updates,
            gae_lambda=gae_lambda,
            use_sde=use_sde,
            sde_sample_freq=sde_sample_freq,
            rollout_buffer_class=rollout_buffer_class,
            rollout_buffer_kwargs=rollout_buffer_kwargs,
            normalize_advantage=normalize_advantage,
            target_kl=target_kl,
            sub_sampling_factor=sub_sampling_factor,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=False,
        )
        self.fisher_sub_sampling_factor = fisher_sub_sampling_factor
        self.cost_limit = None if cost_limit is None else float(cost_limit)
        self.cost_gamma = cost_gamma
        self.cost_gae_lambda = cost_gae_lambda
        self.cost_info_key = cost_info_key
        self.cost_limit_info_key = cost_limit_info_key
        self.estimated_cost_info_key = estimated_cost_info_key
        self.estimated_cost_limit_info_key = estimated_cost_limit_info_key
        # Saved with the model, so `load` can tell a PCPO zip from a TRPO or FPO one (they share attributes).
        self.algorithm_name = type(self).__name__
        self.model_format = MODEL_FORMAT  # saved too: `load` rebuilds older models as they were trained
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        # A policy that needs its own env wrapping or training keys sets them up around the build (PolcoPolicy).
        setup = getattr(self.policy_class, "algorithm_setup", None)
        with setup(self) if setup is not None else nullcontext():
            if self.rollout_buffer_class is None:
                dict_obs = isinstance(self.observation_space, spaces.Dict)
                self.rollout_buffer_class = DictCostRolloutBuffer if dict_obs else CostRolloutBuffer
            if not issubclass(self.rollout_buffer_class, CostBufferMixin):
                raise TypeError(f"{type(self).__name__} needs a rollout buffer that stores costs (see CostBufferMixin)")
            # Idempotent (also runs on load, where the saved kwargs already hold these keys).
            self.rollout_buffer_kwargs = {
                **self.rollout_buffer_kwargs,
                "cost_gamma": self.cost_gamma,
                "cost_gae_lambda": self.cost_gae_lambda,
            }
            super()._setup_model()
        self._record_env_kind(self.env)
        if not hasattr(self.policy, "forward_with_costs"):
            raise TypeError(
                f"{type(self).__name__} needs a policy with a cost value head: use one of {self.policy_aliases.names()} "
                "or a subclass of sb3_polco.algos.pcpo.policies.CostActorCriticPolicy"
            )

    def _record_env_kind(self, env) -> None:
        """Keep the constraint kind of ``env`` (a Hazard World env's ``kind``) as ``env_kind`` and where its texts
        come from as ``env_texts`` (:func:`~sb3_polco.text.describe_texts`), saved with the model, so that loading
        code can refuse an env of another kind and warn about other texts; a model restored from a file keeps its
        own when no env is given or the env has none."""
        from sb3_polco.text import describe_texts

        kind, source = env_attribute(env, "kind"), env_text_source(env)
        if isinstance(kind, str):
            self.env_kind = kind
        elif not hasattr(self, "env_kind"):
            self.env_kind = None
        if source is not None:
            self.env_texts = describe_texts(source)
        elif not hasattr(self, "env_texts"):
            self.env_texts = None

    def set_env(self, env, force_reset: bool = True) -> None:
        wrap = getattr(self.policy_class, "wrap_algorithm_env", None)
        if wrap is not None:
            env = wrap(self._wrap_env(env, self.verbose), self.policy)
        super().set_env(env, force_reset)
        self._record_env_kind(self.env)

    @classmethod
    def load(cls, path, env=None, device="auto", custom_objects=None, print_system_info=False, force_reset=True,
             unsafe_pickle: bool = False, **kwargs):
        """SB3's ``load``, opening the file without running code from it; ``env`` is wrapped as the policy needs
        (``set_env``).

        :param unsafe_pickle: unpickle the file's serialized entries with cloudpickle as SB3 does, which runs
            whatever code the file asks for: only for a file you trust that the safe loader refuses
            (:mod:`sb3_polco.algos.common.safe_load`)
        :raises UnsafeModelError: the file asks to run something while being opened
        :raises ValueError: not a model of this algorithm, or a damaged file (the message names it)
        """
        from sb3_polco.algos.common.safe_load import decode_serialized_entries, read_data_json

        data = read_data_json(path)
        saved_format = data.get("model_format", 1)
        if env is not None:
            env = cls._wrap_env(env, verbose=0)
            kwargs["n_envs"] = env.num_envs  # sizes the rollout buffer, as SB3's load does for its env
        custom_objects = dict(custom_objects or {})
        if not unsafe_pickle:
            # Every serialized entry given as a custom object: SB3 then calls cloudpickle.loads on none of them.
            custom_objects = {**decode_serialized_entries(path, skip=set(custom_objects), data=data), **custom_objects}
        try:
            model = super().load(path, env=None, device=device, custom_objects=custom_objects,
                                 print_system_info=print_system_info, force_reset=force_reset, **kwargs)
        except (RuntimeError, EOFError, KeyError, pickle.UnpicklingError, zipfile.BadZipFile) as error:
            # A damaged weights entry, or weights of another architecture: one line, not a torch traceback.
            reason = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
            raise ValueError(f"{path} cannot be loaded as a {cls.__name__} model: {reason}") from error
        saved = getattr(model, "algorithm_name", cls.__name__)  # models saved before the name was kept lack it
        if saved != cls.__name__:
            # The command line picks the class with --algo: name that option too, as the unsafe-pickle refusal does.
            raise ValueError(f"{path} holds a {saved} model, not {cls.__name__}: load it with {saved}.load "
                             f"(command line: --algo {saved.lower()})")
        _restore_older_policy_defaults(model, saved_format)
        if env is not None:
            model.set_env(env, force_reset=force_reset)
        return model

    def learn(
        self: SelfCostTRPO,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1,
        tb_log_name: str | None = None,
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfCostTRPO:
        """SB3's ``learn``; the TensorBoard run is named after the algorithm (``PCPO_1``, ``TRPO_1``, ...) unless
        ``tb_log_name`` is given."""
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name or type(self).__name__,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )

    def _excluded_save_params(self) -> list[str]:
        # Episode trackers are per-run state (sized by the env count), rebuilt by `_setup_learn`.
        return [*super()._excluded_save_params(), "_ep_cost_tracker", "_est_cost_tracker"]

    def _setup_learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ) -> tuple[int, BaseCallback]:
        envs_reset = reset_num_timesteps or self._last_obs is None
        result = super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)
        tracker = getattr(self, "_ep_cost_tracker", None)
        if envs_reset or tracker is None or tracker.n_envs != self.n_envs:
            self._reset_cost_trackers()
            self._costs_are_estimated = False
        return result

    def restart_episodes(self, seed: int) -> None:
        """
        Seed everything from ``seed`` (Python, numpy, torch, the action space, the envs) and start new episodes in
        every env, with fresh episode-cost trackers: the state of the run after this call depends only on the model
        (parameters, optimiser, counters) and ``seed``, which is what makes a resumed run the same as an
        uninterrupted one (:mod:`sb3_polco.cli.checkpoints`). The episodes in progress are cut short, as at the end of
        a rollout (rewards and costs bootstrapped from the critics).
        """
        self.set_random_seed(seed)
        self._last_obs = self.env.reset()
        self._last_episode_starts = np.ones((self.env.num_envs,), dtype=bool)
        self._reset_cost_trackers()

    def _reset_cost_trackers(self) -> None:
        """New trackers of the true and of the estimated episode costs (no episode, no running cost)."""
        self._ep_cost_tracker = EpisodeCostTracker(self.n_envs, self._stats_window_size)
        self._est_cost_tracker = EpisodeCostTracker(self.n_envs, self._stats_window_size)

    @property
    def _train_cost_tracker(self) -> EpisodeCostTracker:
        """Episodes of the costs the update trains on: the true ones, unless the estimation hooks changed them."""
        return self._est_cost_tracker if self._costs_are_estimated else self._ep_cost_tracker

    # ----------------------------------------------------------------------------------------------------------------
    # Hooks
    # ----------------------------------------------------------------------------------------------------------------
    def _estimate_costs(
        self,
        obs: th.Tensor | dict[str, th.Tensor],
        actions: np.ndarray,
        new_obs: np.ndarray | dict[str, np.ndarray],
        dones: np.ndarray,
        infos: Sequence[dict[str, Any]],
        true_costs: np.ndarray,
    ) -> np.ndarray:
        """
        The per-step costs the update trains on (cost critic, cost advantages, ``b``).

        In order: the policy's ``estimated_cost(obs, actions, new_obs, dones, infos) -> array (n_envs,)`` if it
        has one; else ``info[estimated_cost_info_key]`` if that argument is set; else the env's true costs.
        (POLCO: costs predicted by the constraint interpreter; the agent does not know the true cost function.)
        Override for other sources. ``rollout/ep_cost_*`` always logs the true costs.

        :param obs: observations the actions were taken in (tensor on the policy device)
        :param actions: actions taken, as stored in the buffer
        :param new_obs: observations after the step (for done envs: the next episode's first observation; the
            terminal one is ``infos[i]["terminal_observation"]``)
        :param dones: end-of-episode flags
        :param infos: step infos
        :param true_costs: ``info[cost_info_key]`` of every env
        :return: costs, shape ``(n_envs,)``
        """
        estimator = getattr(self.policy, "estimated_cost", None)
        if estimator is None:
            if self.estimated_cost_info_key is not None:
                return read_info_values(infos, self.estimated_cost_info_key, "estimated per-step cost")
            return true_costs
        with th.no_grad():
            costs = estimator(obs, actions, new_obs, dones, infos)
        if isinstance(costs, th.Tensor):
            costs = costs.cpu().numpy()
        return np.asarray(costs, dtype=np.float32).reshape(self.n_envs)

    def _estimate_cost_limits(
        self, obs: th.Tensor | dict[str, th.Tensor], infos: Sequence[dict[str, Any]], true_limits: np.ndarray
    ) -> np.ndarray:
        """
        The per-episode cost limit the update trains with (``b = J_C − h``).

        In order: the policy's ``estimated_cost_limit(obs, infos) -> array (n_envs,)`` if it has one (POLCO: ĥ_C
        from the interpreter); else ``info[estimated_cost_limit_info_key]`` if that argument is set; else the true
        limit (``cost_limit``, or ``info[cost_limit_info_key]``).

        :param obs: observations of this step (tensor on the policy device)
        :param infos: step infos
        :param true_limits: the true limit of every env's current episode
        :return: limits, shape ``(n_envs,)``
        """
        estimator = getattr(self.policy, "estimated_cost_limit", None)
        if estimator is None:
            if self.estimated_cost_limit_info_key is not None:
                return read_info_values(infos, self.estimated_cost_limit_info_key, "estimated episode cost limit")
            return true_limits
        with th.no_grad():
            limits = estimator(obs, infos)
        if isinstance(limits, th.Tensor):
            limits = limits.cpu().numpy()
        return np.asarray(limits, dtype=np.float32).reshape(self.n_envs)

    def _shape_rewards(self, rewards: np.ndarray, costs: np.ndarray) -> np.ndarray:
        """
        Rewards stored in the buffer, given the env rewards and the training costs. Identity here; FPO penalises.

        :param rewards: env rewards
        :param costs: training costs
        :return: rewards to learn from
        """
        return rewards

    # ----------------------------------------------------------------------------------------------------------------
    # Rollouts
    # ----------------------------------------------------------------------------------------------------------------
    def collect_rollouts(
        self,
        env: VecEnv,
        callback: BaseCallback,
        rollout_buffer: RolloutBuffer,
        n_rollout_steps: int,
    ) -> bool:
        """
        ``OnPolicyAlgorithm.collect_rollouts`` with costs. What differs from the parent is marked ``# [cost]``:
        costs and limits are read from the infos and tracked; the time-limit bootstrap applies to rewards only
        (:meth:`_bootstrap_truncated`); the buffer gets costs and cost values; and the values V and V_C of the
        rollout's states come from one batched critic pass after the last step instead of one small pass per step
        (the critic does not change during the rollout, so they are the same values; on the CPU a pass over 50
        states costs several times its share of a pass over thousands).

        :param env: the training environment
        :param callback: callback called at each step (and at the beginning and end of the rollout)
        :param rollout_buffer: buffer to fill (a cost rollout buffer)
        :param n_rollout_steps: number of experiences to collect per environment
        :return: True if ``n_rollout_steps`` were collected, False if the callback stopped the rollout
        """
        assert self._last_obs is not None, "No previous observation was provided"
        self.policy.set_training_mode(False)

        n_steps = 0
        rollout_buffer.reset()
        if self.use_sde:
            self.policy.reset_noise(env.num_envs)

        no_values = th.zeros(env.num_envs, 1)  # filled in by `_fill_values` at the end
        # [cost] b uses the episodes finished during this rollout
        self._ep_cost_tracker.start_rollout()
        self._est_cost_tracker.start_rollout()
        callback.on_rollout_start()

        while n_steps < n_rollout_steps:
            if self.use_sde and self.sde_sample_freq > 0 and n_steps % self.sde_sample_freq == 0:
                self.policy.reset_noise(env.num_envs)

            with th.no_grad():
                obs_tensor = obs_as_tensor(self._last_obs, self.device)  # type: ignore[arg-type]
                # [cost] Actor only: the values of the whole rollout come after it, in one batched pass.
                distribution = self.policy.get_distribution(obs_tensor)
                actions = distribution.get_actions()
                log_probs = distribution.log_prob(actions)
            actions = actions.reshape((-1, *self.action_space.shape)).cpu().numpy()

            new_obs, rewards, dones, infos = env.step(self._clip_actions(actions))
            self.num_timesteps += env.num_envs

            callback.update_locals(locals())
            if not callback.on_step():
                return False

            self._update_info_buffer(infos, dones)
            n_steps += 1

            if isinstance(self.action_space, spaces.Discrete):
                actions = actions.reshape(-1, 1)

            check_finite(np.asarray(rewards, dtype=np.float64), "reward", self.num_timesteps)  # [cost]
            costs = self._record_costs(obs_tensor, actions, new_obs, dones, infos)  # [cost]
            rewards = self._shape_rewards(rewards, costs)  # [cost] FPO: r − penalty · c
            self._bootstrap_truncated(rewards, costs, dones, infos)

            rollout_buffer.add(
                self._last_obs,  # type: ignore[arg-type]
                actions,
                rewards,
                self._last_episode_starts,  # type: ignore[arg-type]
                no_values,
                log_probs,
                cost=costs,  # [cost]
                cost_value=no_values,  # [cost]
            )
            self._last_obs = new_obs  # type: ignore[assignment]
            self._last_episode_starts = dones

        self._fill_values(rollout_buffer)  # [cost]
        with th.no_grad():
            values, cost_values = self.policy.predict_values_and_costs(obs_as_tensor(new_obs, self.device))  # type: ignore[arg-type]

        rollout_buffer.compute_returns_and_advantage(last_values=values, dones=dones, last_cost_values=cost_values)

        callback.update_locals(locals())
        callback.on_rollout_end()
        return True

    def _fill_values(self, rollout_buffer: RolloutBuffer) -> None:
        """Set the buffer's ``values`` and ``cost_values`` (n_steps, n_envs) from the critic, over all its states."""
        shape = rollout_buffer.values.shape
        n_states = shape[0] * shape[1]
        observations = rollout_buffer.observations
        if isinstance(observations, dict):
            flat = {key: obs.reshape(n_states, *obs.shape[2:]) for key, obs in observations.items()}
        else:
            flat = observations.reshape(n_states, *observations.shape[2:])
        values, cost_values = [], []
        with th.no_grad():
            for start in range(0, n_states, CHUNK_SIZE):
                part = index_observations(flat, slice(start, start + CHUNK_SIZE))
                value, cost_value = self.policy.predict_values_and_costs(obs_as_tensor(part, self.device))
                values.append(value.flatten().cpu().numpy())
                cost_values.append(cost_value.flatten().cpu().numpy())
        rollout_buffer.values[:] = np.concatenate(values).reshape(shape)
        rollout_buffer.cost_values[:] = np.concatenate(cost_values).reshape(shape)  # type: ignore[attr-defined]

    def _clip_actions(self, actions: np.ndarray) -> np.ndarray:
        # As OnPolicyAlgorithm.collect_rollouts: unscale squashed actions, else clip Gaussian samples to the bounds.
        if isinstance(self.action_space, spaces.Box):
            if self.policy.squash_output:
                return self.policy.unscale_action(actions)
            return np.clip(actions, self.action_space.low, self.action_space.high)
        return actions

    def _record_costs(
        self,
        obs: th.Tensor | dict[str, th.Tensor],
        actions: np.ndarray,
        new_obs: np.ndarray | dict[str, np.ndarray],
        dones: np.ndarray,
        infos: Sequence[dict[str, Any]],
    ) -> np.ndarray:
        """
        Read the true costs and limits, track both true and training episode costs, return the per-step costs the
        update trains on: the training costs (``constraint == "relative"``: divided by the episode's h + 1), or with
        ``constraint == "excess"`` the part of each step's training
        cost beyond its episode's budget ``B = h − margin``, ``max(0, spent + c − B) − max(0, spent − B)`` (``spent``
        the episode's training cost before the step), whose episode sum is ``max(0, C − B)``.
        """
        true_costs = read_costs(infos, self.cost_info_key)
        true_limits = read_cost_limits(infos, self.cost_limit, self.cost_limit_info_key)
        check_finite(true_costs, "cost", self.num_timesteps, self.cost_info_key)
        limit_key = None if self.cost_limit is not None else self.cost_limit_info_key
        check_finite(true_limits, "cost limit", self.num_timesteps, limit_key)
        costs = self._estimate_costs(obs, actions, new_obs, dones, infos, true_costs)
        limits = self._estimate_cost_limits(obs, infos, true_limits)
        estimated = costs is not true_costs or limits is not true_limits
        if estimated:
            check_finite(np.asarray(costs, dtype=np.float64), "estimated cost", self.num_timesteps,
                         self.estimated_cost_info_key)
            check_finite(np.asarray(limits, dtype=np.float64), "estimated cost limit", self.num_timesteps,
                         self.estimated_cost_limit_info_key)
        spent = (self._est_cost_tracker if estimated else self._ep_cost_tracker).running_cost.copy()

        self._ep_cost_tracker.update(true_costs, true_limits, dones)
        if estimated:
            # From now on b comes from the estimated costs and limits (a second tracker, only then: it costs time).
            self._costs_are_estimated = True
            self._est_cost_tracker.update(costs, limits, dones)
        if self.constraint == "relative":
            # Each episode's cost in units of its budget + 1: the episode sum is C / (h + 1).
            return (np.asarray(costs, dtype=np.float64) / (np.asarray(limits, dtype=np.float64) + 1.0)).astype(np.float32)
        if self.constraint == "excess":
            budget = limits - getattr(self, "cost_limit_margin", 0.0)  # PCPO's margin lowers the budget
            return (np.maximum(spent + costs - budget, 0.0) - np.maximum(spent - budget, 0.0)).astype(np.float32)
        return np.array(costs, dtype=np.float32)

    def _bootstrap_truncated(
        self, rewards: np.ndarray, costs: np.ndarray, dones: np.ndarray, infos: Sequence[dict[str, Any]]
    ) -> None:
        """
        Time-limit bootstrap for rewards (SB3 issue #633): a truncated episode did not end, so its last step is
        credited with the discounted value of the state it was cut off in (in place; the truncated envs of a step
        share one critic pass).

        Costs are not bootstrapped (``costs`` is left as it is): the cost limit holds for the cost of one
        time-limited episode, so for costs the time limit is part of the problem and truncation ends the sum as
        termination does. Bootstrapping V_C there, with γ_C = 1, makes the target the cost until the episode is
        *won*, which has no fixed point: V_C grew without bound while the episode cost fell (docs/DESIGN.md,
        "Costs under a time limit").
        """
        truncated = [idx for idx, done in enumerate(dones)
                     if done and infos[idx].get("terminal_observation") is not None
                     and infos[idx].get("TimeLimit.truncated", False)]
        if not truncated:
            return
        terminal = [infos[idx]["terminal_observation"] for idx in truncated]
        if isinstance(terminal[0], dict):
            batch = {key: np.stack([obs[key] for obs in terminal]) for key in terminal[0]}
        else:
            batch = np.stack(terminal)
        with th.no_grad():
            terminal_values = self.policy.predict_values(self.policy.obs_to_tensor(batch)[0])
        rewards[truncated] += self.gamma * terminal_values.flatten().cpu().numpy()

    # ----------------------------------------------------------------------------------------------------------------
    # The update
    # ----------------------------------------------------------------------------------------------------------------
    def train(self) -> None:
        """
        One update on the collected rollout: the policy step and the fit of the reward and cost critics (beside it
        in a second thread when they share no parameter, see :meth:`_critics_run_apart`).

        Replaces ``TRPO.train``. What differs: a second surrogate (cost) and its gradient, the step direction
        (:meth:`_step_direction`; PCPO projects the reward step), the line-search acceptance rule, NaN /
        zero-gradient guards, and the cost critic trained with the reward critic.
        """
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        # The critics fit in a second thread while the policy step runs, when they share no trainable parameter
        # with the actor (the policies' default: separate feature extractors). The two touch disjoint parameters,
        # so the result is the same as one after the other; on the CPU each runs on its own core. The policy step
        # uses the whole batch at once (this first `get` also flattens the buffer before the critic thread reads it).
        data = next(iter(self.rollout_buffer.get(batch_size=None)))
        apart = self._critics_run_apart()
        threads = th.get_num_threads()
        if apart and threads > 1:
            th.set_num_threads(threads // 2)  # the two update threads share the intra-op threads
        try:
            with ThreadPoolExecutor(max_workers=1) as pool:
                critic_fit = pool.submit(self._train_critics, []) if apart else None
                step = self._policy_step(data)
                actor_params, direction, accepted, kl_reached, n_backtracks, logged_b, reward_surrogate, a = step
                if critic_fit is None:
                    value_loss, cost_value_loss = self._train_critics(actor_params)
                else:
                    value_loss, cost_value_loss = critic_fit.result()
        finally:
            th.set_num_threads(threads)

        self._n_updates += 1
        buffer = self.rollout_buffer
        self._log_update(buffer, direction, accepted, kl_reached, n_backtracks, logged_b, reward_surrogate, a,
                         value_loss, cost_value_loss)

    def _policy_step(self, data: CostRolloutBufferSamples) -> tuple:
        """The policy step on the whole batch ``data``, in chunks (see POLICY_CHUNK_SIZE); returns what
        :meth:`train` logs."""
        data = self._sub_sample(data)
        actions = data.actions.long().flatten() if isinstance(self.action_space, spaces.Discrete) else data.actions
        chunks = policy_chunks(len(actions))
        with th.no_grad():
            # As TRPO: a shallow copy keeps the old distribution's parameters (no graph) for the KL.
            old_distributions = [copy.copy(self.policy.get_distribution(index_observations(data.observations, chunk)))
                                 for chunk in chunks]

        advantages = data.advantages
        if self.normalize_advantage:
            advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
        # Centred, not rescaled: the scale of the cost advantages is the scale of the constraint.
        cost_advantages = data.cost_advantages - data.cost_advantages.mean()

        # b = J_C(π_k) − h per episode; the cost surrogate is put in the same units: (per-step mean) × episode length.
        # With the margin m the limit is h − m (for "excess": max(0, C − (h − m)), the costs measured against it too).
        b, episode_length = self._train_cost_tracker.constraint_value(excess=self.constraint == "excess",
                                                                      margin=self.cost_limit_margin,
                                                                      relative=self.constraint == "relative")
        logged_b = b
        if not self.constrained:
            # No cost gradient and a satisfied constraint: the step is the plain reward step and the line search
            # TRPO's (KL <= δ and reward improvement). b is still logged.
            cost_advantages, b = th.zeros_like(cost_advantages), -1.0
        surrogates = Surrogates(data, actions, advantages, cost_advantages, episode_length, chunks)
        actor_params, g, a, reward_surrogate = self._surrogate_gradients(surrogates)

        # The Fisher matrix is averaged over every k-th state of the policy batch: the products with it are most of
        # the update's time, and a smaller sample suffices for the curvature (Schulman et al. use 10%).
        fisher_observations = every_kth(data.observations, self.fisher_sub_sampling_factor)
        if has_closed_form(self.policy):
            # Categorical actions: H v = Jᵀ diag(π) J v, no second-order graph (sb3_polco/algos/common/fisher.py).
            fisher_product = categorical_fisher_product(self.policy, actor_params, fisher_observations, self.cg_damping)
        else:
            # Other distributions: TRPO's Hessian of the mean KL, by a double backward pass.
            grad_kl = self._kl_gradient(actor_params, fisher_observations)
            fisher_product = partial(self.hessian_vector_product, actor_params, grad_kl)
        solve_fisher = partial(conjugate_gradient_solver, fisher_product, max_iter=self.cg_max_steps)
        direction = self._step_direction(g, a, b, fisher_product, solve_fisher)

        accepted, kl_reached, n_backtracks = self._line_search(actor_params, direction, b, surrogates, old_distributions)
        return actor_params, direction, accepted, kl_reached, n_backtracks, logged_b, reward_surrogate, a

    def _step_direction(self, g: th.Tensor, a: th.Tensor, b: float, fisher_product, solve_fisher) -> PCPOStep:
        """The parameter step of this update: TRPO's reward step ``η H⁻¹g`` (``a = 0`` and ``b < 0``: nothing to
        project). PCPO overrides it with the projection onto the linearised cost constraint."""
        return pcpo_step(g, a, b, self.target_kl, fisher_product, solve_fisher)

    def _critics_run_apart(self) -> bool:
        """Whether the critic fit may run beside the policy step: on the CPU, with no trainable parameter shared
        between the critics (critic body, value and cost heads) and the rest of the policy."""
        policy = self.policy
        if self.device.type != "cpu" or getattr(policy, "share_features_extractor", True):
            return False
        critic_modules = [policy.vf_features_extractor, policy.mlp_extractor.value_net, policy.value_net,
                          policy.cost_value_net]
        critic = {id(param) for module in critic_modules for param in module.parameters() if param.requires_grad}
        others = {id(param) for param in policy.parameters() if param.requires_grad} - critic
        shared = {id(param) for module in critic_modules for param in module.parameters()} & others
        return not shared

    def _log_update(self, buffer, direction: PCPOStep, accepted: bool, kl_reached: float, n_backtracks: int,
                    logged_b: float, reward_surrogate: float, a: th.Tensor, value_loss: float,
                    cost_value_loss: float) -> None:
        self.logger.record("train/policy_objective", reward_surrogate)
        self.logger.record("train/value_loss", value_loss)
        self.logger.record("train/cost_value_loss", cost_value_loss)
        self.logger.record("train/explained_variance", explained_variance(buffer.values.flatten(), buffer.returns.flatten()))
        self.logger.record(
            "train/cost_explained_variance",
            explained_variance(buffer.cost_values.flatten(), buffer.cost_returns.flatten()),  # type: ignore[attr-defined]
        )
        self.logger.record("train/kl", kl_reached)
        self.logger.record("train/step_accepted", float(accepted))
        # The same two under TRPO's names, so that TRPO, FPO and PCPO runs line up in one TensorBoard.
        self.logger.record("train/kl_divergence_loss", kl_reached)
        self.logger.record("train/is_line_search_success", float(accepted))
        self.logger.record("train/line_search_backtracks", n_backtracks)
        self.logger.record("train/pcpo_nu", direction.nu)
        self.logger.record("train/pcpo_b", logged_b)
        self.logger.record("train/pcpo_eta", direction.eta)
        self.logger.record("train/pcpo_kl_bound", direction.kl_bound)
        self.logger.record("train/pcpo_predicted_kl", direction.predicted_kl)
        self.logger.record("train/pcpo_guard", float(bool(direction.guard)))
        self.logger.record("train/cost_gradient_norm", a.norm().item())
        if hasattr(self.policy, "log_std"):
            self.logger.record("train/std", th.exp(self.policy.log_std).mean().item())
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        if direction.guard and self.verbose >= 1:
            print(f"PCPO update {self._n_updates}: no step ({direction.guard})")

    def _sub_sample(self, data: CostRolloutBufferSamples) -> CostRolloutBufferSamples:
        # As TRPO's sub_sampling_factor, for the policy step only; also for Dict observations.
        k = self.sub_sampling_factor
        if k <= 1:
            return data
        return CostRolloutBufferSamples(every_kth(data.observations, k), *(tensor[::k] for tensor in data[1:]))

    def _surrogate_gradients(self, surrogates: Surrogates) -> tuple[list[nn.Parameter], th.Tensor, th.Tensor, float]:
        """
        Flat gradients g and a of the reward and cost surrogates w.r.t. the actor parameters, summed over the chunks.

        The actor parameters are the trainable ones the reward surrogate (a function of the action distribution)
        depends on: a frozen interpreter and critic-only layers are left out (``autograd.grad`` fails on tensors that
        do not require grad). Unconstrained (TRPO, FPO): ``a = 0`` without a backward pass.

        :return: actor parameters, g, a, the reward surrogate at θ_k
        """
        trainable = [param for param in self.policy.parameters() if param.requires_grad]
        actor_params: list[nn.Parameter] | None = None
        g = a = None
        reward_total = 0.0
        for chunk in surrogates.chunks:
            reward, cost = surrogates.at(self.policy, chunk)
            if actor_params is None:
                grads = th.autograd.grad(reward, trainable, retain_graph=self.constrained, allow_unused=True)
                actor_params = [param for param, grad in zip(trainable, grads, strict=True) if grad is not None]
                g = flat_gradient([grad for grad in grads if grad is not None], actor_params)
                a = th.zeros_like(g)
            else:
                g += flat_gradient(th.autograd.grad(reward, actor_params, retain_graph=self.constrained, allow_unused=True),
                           actor_params)
            if self.constrained:
                a += flat_gradient(th.autograd.grad(cost, actor_params, allow_unused=True), actor_params)
            reward_total += reward.item()
        for name, gradient in (("reward surrogate gradient g", g), ("cost surrogate gradient a", a)):
            if not bool(th.isfinite(gradient).all()):
                raise NonFiniteError(f"non-finite {name} in update {self._n_updates + 1}: a NaN or infinity reached the "
                                     "advantages or the policy's outputs")
        return actor_params, g, a, reward_total

    def _kl_gradient(self, actor_params: list[nn.Parameter], observations: th.Tensor | dict[str, th.Tensor]) -> th.Tensor:
        """The flat gradient of the mean KL over ``observations`` at θ_k, with its graph (TRPO's Hessian-vector
        products differentiate it again)."""
        with th.no_grad():
            old_distribution = copy.copy(self.policy.get_distribution(observations))
        kl = kl_divergence(self.policy.get_distribution(observations), old_distribution).mean()
        grads = th.autograd.grad(kl, actor_params, create_graph=True, allow_unused=True)
        return flat_gradient(grads, actor_params)

    def _line_search(
        self,
        actor_params: list[nn.Parameter],
        direction: PCPOStep,
        b: float,
        surrogates: Surrogates,
        old_distributions: list[Any],
    ) -> tuple[bool, float, int]:
        """
        Backtracking line search on ``θ_k + α · step``, α = 1, shrink, shrink², ...

        Accepts when the surrogates and KL are finite, the KL is within ``direction.kl_bound``, the cost surrogate
        rises by at most the slack ``max(0, −b)`` (so it must not rise when infeasible), and, only when the
        projection was inactive (ν = 0, the TRPO step), the reward surrogate improves. Reward improvement is not
        required of a projected step: insisting on it (and on KL <= δ) cuts the infeasible-case recovery short.

        :return: whether a step was accepted, the KL reached (0 if not), the number of backtracking steps
        """
        theta_old = parameters_to_vector(actor_params).detach().clone()
        if direction.guard or not bool(direction.step.any()):
            return False, 0.0, 0

        # Surrogates at θ_k (ratio = 1): the reward surrogate is the mean advantage, the cost one is 0 (centred).
        reward_before = surrogates.advantages.mean().item()
        cost_before = surrogates.episode_length * surrogates.cost_advantages.mean().item()
        cost_slack = max(0.0, -b)
        coefficient = 1.0
        with th.no_grad():
            for n_backtracks in range(self.line_search_max_iter):
                vector_to_parameters(theta_old + coefficient * direction.step, actor_params)
                reward_after = cost_after = kl = 0.0
                for chunk, old_distribution in zip(surrogates.chunks, old_distributions, strict=True):
                    reward, cost, distribution = surrogates.at(self.policy, chunk, with_distribution=True)
                    reward_after += reward.item()
                    cost_after += cost.item()
                    # The mean over every element, as the KL of the Fisher and of the bound: Box and MultiBinary
                    # distributions give one value per action dimension.
                    chunk_kl = kl_divergence(distribution, old_distribution)
                    kl += chunk_kl.sum().item() / (surrogates.n_samples * chunk_kl[0].numel())

                finite = np.isfinite([reward_after, cost_after, kl]).all()
                kl_ok = kl <= direction.kl_bound
                cost_ok = cost_after - cost_before <= cost_slack
                reward_ok = direction.nu > 0.0 or reward_after > reward_before
                if finite and kl_ok and cost_ok and reward_ok:
                    return True, kl, n_backtracks
                coefficient *= self.line_search_shrinking_factor

            # No acceptable step: keep the old policy.
            vector_to_parameters(theta_old, actor_params)
        return False, 0.0, self.line_search_max_iter

    def _train_critics(self, actor_params: list[nn.Parameter]) -> tuple[float, float]:
        """
        TRPO's critic regression with a cost term, each loss divided by the variance of its targets in this
        rollout: ``MSE(V, returns) / Var(returns) + MSE(V_C, cost returns) / Var(cost returns)``.

        What differs from the plain sum: the two critics share a body, and episode costs (γ_C = 1, tens per
        episode in Hazard World) dwarf the sparse rewards, so an unweighted sum trains the shared layers for the cost
        alone. Divided by their variances both losses are 1 − explained variance, and weigh the same. On one
        Budgetary rollout, 30 critic epochs reached a reward explained variance of 0.40 with the sum and 0.78 so
        (cost: 0.74 and 0.70; ``experiments/critic_check.py loss``, docs/PCPO.md).

        :param actor_params: parameters of the policy step, whose gradients are dropped (shared layers must stay
            inside the trust region)
        :return: mean reward and cost value losses (plain MSE)
        """
        buffer = self.rollout_buffer
        value_scale = 1.0 / max(float(np.var(buffer.returns)), 1e-8)
        cost_scale = 1.0 / max(float(np.var(buffer.cost_returns)), 1e-8)  # type: ignore[attr-defined]
        value_losses, cost_value_losses = [], []
        for _ in range(self.n_critic_updates):
            for batch in buffer.get(self.batch_size):
                values, cost_values = self.policy.predict_values_and_costs(batch.observations)
                value_loss = F.mse_loss(batch.returns, values.flatten())
                cost_value_loss = F.mse_loss(batch.cost_returns, cost_values.flatten())  # type: ignore[attr-defined]
                value_losses.append(value_loss.item())
                cost_value_losses.append(cost_value_loss.item())
                if not np.isfinite([value_losses[-1], cost_value_losses[-1]]).all():
                    raise NonFiniteError(f"non-finite critic loss (value {value_losses[-1]}, cost value "
                                         f"{cost_value_losses[-1]}) in update {self._n_updates + 1}")

                self.policy.optimizer.zero_grad()
                (value_scale * value_loss + cost_scale * cost_value_loss).backward()
                for param in actor_params:
                    param.grad = None
                self.policy.optimizer.step()
        return float(np.mean(value_losses)), float(np.mean(cost_value_losses))


    # ----------------------------------------------------------------------------------------------------------------
    # Logging
    # ----------------------------------------------------------------------------------------------------------------
    def dump_logs(self, iteration: int = 0) -> None:
        """Record the episode cost metrics (true env costs; estimated ones too when they differ), then dump."""
        self._ep_cost_tracker.record(self.logger)
        if self._costs_are_estimated:
            self._est_cost_tracker.record(self.logger, prefix="rollout/ep_est_cost")
        super().dump_logs(iteration)


# Not written out in the class body, so the lines exist once (the subclasses get them in __init_subclass__).
CostTRPO.__doc__ = CostTRPO.__doc__.rstrip() + "\n" + SHARED_PARAMETERS
