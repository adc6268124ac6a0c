"""sb3-contrib's TRPO plus everything a constrained algorithm needs from the rollouts: costs, cost critic, cost GAE.

:class:`CostTRPO` is the shared base of :class:`~sb3_polco.PCPO`, whose ``train`` replaces TRPO's and also serves
the TRPO and FPO baselines (FPO shapes the reward with :meth:`CostTRPO._shape_rewards`).
"""

from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np
import torch as th
from gymnasium import spaces
from sb3_contrib import TRPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import obs_as_tensor
from stable_baselines3.common.vec_env import VecEnv

from sb3_polco.algos.common.buffers import (
    CHUNK_SIZE,
    CostBufferMixin,
    CostRolloutBuffer,
    DictCostRolloutBuffer,
    index_observations,
)
from sb3_polco.algos.common.costs import (
    EpisodeCostTracker,
    check_finite,
    read_cost_limits,
    read_costs,
    read_info_values,
)
from sb3_polco.algos.common.polco_support import PolcoSupportMixin, env_attribute, env_text_source
from sb3_polco.algos.common.policies import policy_aliases


class CostTRPO(PolcoSupportMixin, TRPO):
    """
    TRPO (sb3-contrib) that also collects per-step costs, trains nothing new by itself, and logs episode costs.

    Compared with TRPO, each rollout step also

    * reads the cost ``info[cost_info_key]`` and, when ``cost_limit`` is ``None``, the episode's limit
      ``info[cost_limit_info_key]``;
    * passes them through :meth:`_estimate_costs` / :meth:`_estimate_cost_limits` (identity by default; the hook for
      costs estimated by the policy, e.g. POLCO's constraint interpreter), which give the *training* costs;
    * stores the training cost and the cost value ``V_C(s)`` (policy head ``cost_value_net``) in the rollout buffer,
      which computes cost returns and cost GAE with ``cost_gamma`` / ``cost_gae_lambda``;
    * tracks per-env episode costs: the true env costs for ``rollout/ep_cost_*``, the training costs for the
      constraint value ``b``.

    See :class:`sb3_contrib.TRPO` for the arguments not listed here.

    :param cost_limit: per-episode cost limit h, or ``None`` to read each episode's limit from
        ``info[cost_limit_info_key]`` (Hazard World: h_C changes per episode)
    :param cost_gamma: discount factor for costs γ_C (paper: 1.0, undiscounted episode cost)
    :param cost_gae_lambda: GAE λ_C for cost advantages (paper: 0.9)
    :param cost_info_key: info key of the per-step cost
    :param cost_limit_info_key: info key of the per-episode cost limit
    :param estimated_cost_info_key: if set, the update trains on ``info[estimated_cost_info_key]`` instead of the
        true cost (e.g. ``"estimated_cost"``, where POLCO's env wrapper puts the interpreter's estimate)
    :param estimated_cost_limit_info_key: if set, ``b`` uses ``info[estimated_cost_limit_info_key]`` as the limit
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = policy_aliases
    #: what the update constrains: "mean" (the paper's E[C − h] <= 0) or "excess" (E[max(0, C − h)] <= 0; set by PCPO)
    constraint: str = "mean"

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
        self.cost_limit = None if cost_limit is None else float(cost_limit)
        self.cost_gamma = cost_gamma
        self.cost_gae_lambda = cost_gae_lambda
        self.cost_info_key = cost_info_key
        self.cost_limit_info_key = cost_limit_info_key
        self.estimated_cost_info_key = estimated_cost_info_key
        self.estimated_cost_limit_info_key = estimated_cost_limit_info_key
        # Saved with the model, so `load` can tell a PCPO zip from a TRPO or FPO one (they share attributes).
        self.algorithm_name = type(self).__name__
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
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
        super().set_env(env, force_reset)
        self._record_env_kind(self.env)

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
        uninterrupted one (:mod:`sb3_polco.checkpoints`). The episodes in progress are cut short, as at the end of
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
    # Logging
    # ----------------------------------------------------------------------------------------------------------------
    def dump_logs(self, iteration: int = 0) -> None:
        """Record the episode cost metrics (true env costs; estimated ones too when they differ), then dump."""
        self._ep_cost_tracker.record(self.logger)
        if self._costs_are_estimated:
            self._est_cost_tracker.record(self.logger, prefix="rollout/ep_est_cost")
        super().dump_logs(iteration)
