"""Fixed Penalty Optimization (FPO): the POLCO paper's fixed-penalty baseline."""

from typing import Any, TypeVar

import numpy as np
import torch as th
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule

from sb3_polco.algos.trpo.trpo import TRPO

SelfFPO = TypeVar("SelfFPO", bound="FPO")


class FPO(TRPO):
    """
    Fixed Penalty Optimization (FPO): TRPO on the penalised reward ``r_t − penalty · c_t``.

    The fixed-penalty baseline of POLCO (Yang et al. 2021, "Safe Reinforcement Learning with Natural Language
    Constraints", https://arxiv.org/abs/2010.05150; "PN w/ FPO" in its figures, penalty 1 per unit of cost). The
    policy update is :class:`sb3_polco.TRPO`'s (PCPO's without the projection); only the rewards stored in the
    rollout buffer are penalised. ``rollout/ep_rew_mean`` still reports the env's reward, and the cost metrics
    (``rollout/ep_cost_mean``, ``rollout/ep_cost_violation``) are logged as for PCPO. The cost limit only enters the
    violation metric; the penalty does not depend on it. ``value_net`` is fitted to the penalised return.

    See :class:`sb3_polco.PCPO` (and :class:`sb3_contrib.TRPO`) for the other arguments.

    :param policy: the policy model to use (MlpPolicy, CnnPolicy, MultiInputPolicy, ...)
    :param env: the environment to learn from (if registered in Gym, can be str)
    :param penalty: cost penalty coefficient (paper: 1.0)
    :param learning_rate: learning rate of the value function, can be a schedule
    :param n_steps: number of steps to run for each environment per update
    :param batch_size: minibatch size for the value function
    :param gamma: discount factor
    :param cg_max_steps: maximum number of conjugate gradient steps
    :param cg_damping: damping in the Fisher-vector products
    :param line_search_shrinking_factor: step-size reduction factor of the line search
    :param line_search_max_iter: maximum number of line-search iterations
    :param n_critic_updates: number of critic updates per policy update
    :param gae_lambda: GAE λ
    :param use_sde: whether to use generalized State Dependent Exploration
    :param sde_sample_freq: sample a new noise matrix every n steps when using gSDE
    :param rollout_buffer_class: rollout buffer class (a cost buffer; ``None``: chosen from the observation space)
    :param rollout_buffer_kwargs: keyword arguments for the rollout buffer
    :param normalize_advantage: whether to normalize the advantage
    :param target_kl: trust region δ
    :param sub_sampling_factor: sub-sample the batch to make computation faster
    :param fisher_sub_sampling_factor: average the Fisher matrix over every k-th state of the policy batch only
    :param cost_limit: per-episode cost limit for the violation metric, or ``None`` to read it from the infos
    :param cost_gamma: discount factor for costs (cost critic and returns; logging only for FPO)
    :param cost_gae_lambda: GAE λ for costs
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

    def __init__(
        self,
        policy: str | type[ActorCriticPolicy],
        env: GymEnv | str,
        penalty: float = 1.0,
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
        if penalty < 0:
            raise ValueError(f"penalty must be >= 0, got {penalty}")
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
            fisher_sub_sampling_factor=fisher_sub_sampling_factor,
            cost_limit=cost_limit,
            cost_gamma=cost_gamma,
            cost_gae_lambda=cost_gae_lambda,
            cost_info_key=cost_info_key,
            cost_limit_info_key=cost_limit_info_key,
            estimated_cost_info_key=estimated_cost_info_key,
            estimated_cost_limit_info_key=estimated_cost_limit_info_key,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=False,
        )
        self.penalty = penalty
        if _init_setup_model:
            self._setup_model()

    def _shape_rewards(self, rewards: np.ndarray, costs: np.ndarray) -> np.ndarray:
        # The fixed-penalty objective: every unit of (training) cost costs `penalty` units of reward.
        return (rewards - self.penalty * costs).astype(np.float32)

    def learn(
        self: SelfFPO,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1,
        tb_log_name: str = "FPO",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfFPO:
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )
