"""Projection-based Constrained Policy Optimization (PCPO) on top of sb3-contrib's TRPO."""

import copy
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from functools import partial
from typing import Any, NamedTuple, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from sb3_contrib.common.utils import conjugate_gradient_solver
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.distributions import kl_divergence
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import explained_variance
from torch import nn
from torch.nn import functional as F
from torch.nn.utils import parameters_to_vector, vector_to_parameters

from sb3_polco.algos.common.buffers import CHUNK_SIZE, CostRolloutBufferSamples, index_observations
from sb3_polco.algos.common.cost_trpo import CostTRPO
from sb3_polco.algos.common.costs import NonFiniteError
from sb3_polco.algos.common.fisher import categorical_fisher_product, has_closed_form
from sb3_polco.algos.common.projection import PROJECTIONS, PCPOStep, Projection, limit_recovery, pcpo_step

SelfPCPO = TypeVar("SelfPCPO", bound="PCPO")

#: the constraints PCPO can keep (see its ``constraint`` argument)
CONSTRAINTS = ("mean", "excess", "relative")


def _every(observations: th.Tensor | dict[str, th.Tensor], k: int) -> th.Tensor | dict[str, th.Tensor]:
    """Every k-th sample of a batch of (Dict) observations."""
    return observations if k <= 1 else index_observations(observations, slice(None, None, k))


#: Passes of the policy step over the whole batch (gradients, line search) go in chunks of this many states; the
#: sums are the same (see CHUNK_SIZE).
POLICY_CHUNK_SIZE = CHUNK_SIZE


def _chunks(n_samples: int, size: int = POLICY_CHUNK_SIZE) -> list[slice]:
    return [slice(start, min(start + size, n_samples)) for start in range(0, n_samples, size)]



def _flat(grads: Sequence[th.Tensor | None], params: Sequence[nn.Parameter]) -> th.Tensor:
    """One flat vector of per-parameter gradients (zeros where a parameter got none)."""
    return th.cat([(th.zeros_like(p) if grad is None else grad).reshape(-1) for p, grad in zip(params, grads, strict=True)])


class _Surrogates(NamedTuple):
    """The batch of one policy step and its surrogates, evaluated chunk by chunk.

    ``reward = mean(A · ratio)`` and ``cost = L̄ · mean(A_C · ratio)`` (L̄ the mean episode length, so the cost
    surrogate is per episode, like ``b``); :meth:`at` gives one chunk's share of both means.
    """

    data: CostRolloutBufferSamples
    actions: th.Tensor
    advantages: th.Tensor
    cost_advantages: th.Tensor
    episode_length: float
    chunks: list[slice]

    @property
    def n_samples(self) -> int:
        return len(self.actions)

    def at(self, policy: ActorCriticPolicy, chunk: slice, with_distribution: bool = False):
        distribution = policy.get_distribution(index_observations(self.data.observations, chunk))
        ratio = th.exp(distribution.log_prob(self.actions[chunk]) - self.data.old_log_prob[chunk])
        reward = (self.advantages[chunk] * ratio).sum() / self.n_samples
        cost = self.episode_length * (self.cost_advantages[chunk] * ratio).sum() / self.n_samples
        return (reward, cost, distribution) if with_distribution else (reward, cost)


class PCPO(CostTRPO):
    """
    Projection-based Constrained Policy Optimization (PCPO).

    Paper: Yang, Rosca, Narasimhan, Ramadge, "Projection-Based Constrained Policy Optimization", ICLR 2020,
    https://arxiv.org/abs/2010.03152. Used as the policy optimiser of POLCO (Yang et al. 2021, "Safe Reinforcement
    Learning with Natural Language Constraints", https://arxiv.org/abs/2010.05150).

    Each update takes TRPO's reward step inside the trust region δ (``target_kl``), then projects it onto the set of
    policies that satisfy the linearised cost constraint ``J_C(π) <= h``::

        x = H⁻¹g,  η = sqrt(2δ / gᵀx),  ν = max(0, (η aᵀx + b) / aᵀL⁻¹a),  θ ← θ + η x − ν L⁻¹a

    with g, a the gradients of the reward and cost surrogates, H the Fisher matrix (conjugate gradient, as TRPO),
    L = H (``projection="kl"``) or I (``"l2"``), and ``b = J_C(π_k) − h``. Units: ``b`` is per episode (mean over the
    episodes finished in the last rollout of episode cost − that episode's limit) and ``a`` is put in the same
    units by multiplying the per-step cost surrogate by the mean length of those episodes. A backtracking line
    search accepts a step on the KL bound (δ, or δ + b²/(2 aᵀH⁻¹a) when infeasible, capped at
    ``recovery_kl_factor · δ``) and on the cost surrogate (it may not rise above the slack ``max(0, −b)``), and on
    reward improvement only when no projection was needed (then the update is exactly TRPO's). Reward advantages
    are normalised as in TRPO; cost advantages are only centred, so their scale (the cost) is kept.

    The cost critic ``cost_value_net`` is trained with the reward critic. By default the update trains on the env's
    true cost ``info[cost_info_key]``; see :meth:`_estimate_costs` for estimated costs (POLCO's interpreter).

    See :class:`sb3_contrib.TRPO` for the arguments shared with TRPO (same defaults; the paper uses
    ``target_kl=1e-3``, ``gamma=0.99``, ``gae_lambda=0.95`` and a batch of 10,000 steps).

    :param policy: the policy model to use (MlpPolicy, CnnPolicy, MultiInputPolicy, or a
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
        ``info[cost_limit_info_key]``
    :param projection: ``"kl"`` (project in the Fisher norm, L = H) or ``"l2"`` (Euclidean, L = I)
    :param recovery_kl_factor: an infeasible (recovery) step may reach a KL of at most
        ``min(δ + b²/(2 aᵀH⁻¹a), recovery_kl_factor · δ)``; longer ones are shortened along the same direction.
        ``None``: the paper's bound only. Not in the paper: when b is large and aᵀH⁻¹a small (a policy far above
        its limit, nearly deterministic) the linearised projection asks for a step far outside the region where
        the linearisation holds, and taking it collapses the policy (see docs/PCPO.md)
    :param cost_limit_margin: enforce ``J_C <= h − margin`` instead of ``J_C <= h`` (b is raised by the margin).
        Not in the paper: the projection uses a linearised constraint and a noisy estimate of b, so the constraint
        value ends up hovering around 0, half of the time above it; a margin moves that band below the limit
        (docs/RESULTS.md)
    :param constraint: ``"mean"`` (the paper's: the mean over episodes of episode cost − that episode's limit is
        kept <= 0) or ``"excess"`` (the mean of max(0, episode cost − limit) is kept <= 0: each episode's overspending
        counts, and under-spending a large budget no longer pays for a small one; the costs the critic and the cost
        surrogate see are then the per-step excess over the budget) or ``"relative"`` (the mean of
        (episode cost − limit) / (limit + 1) is kept <= −margin: an episode's over- or under-spending in units of its
        budget, so under-spending a large budget earns a small budget less; the costs trained on are c / (h + 1))
    :param cost_gamma: discount factor γ_C for costs
    :param cost_gae_lambda: GAE λ_C for cost advantages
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

    #: project the reward step onto the cost constraint (False in the TRPO and FPO baselines)
    constrained: bool = True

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
        projection: Projection = "kl",
        recovery_kl_factor: float | None = 10.0,
        cost_limit_margin: float = 0.0,
        constraint: str = "mean",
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
        if projection not in PROJECTIONS:
            raise ValueError(f"projection must be one of {PROJECTIONS}, got {projection!r}")
        if recovery_kl_factor is not None and recovery_kl_factor < 1.0:
            raise ValueError(f"recovery_kl_factor must be >= 1 (or None), got {recovery_kl_factor}")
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
        if constraint not in CONSTRAINTS:
            raise ValueError(f"constraint must be one of {CONSTRAINTS}, got {constraint!r}")
        self.constraint = constraint
        if cost_limit_margin < 0:
            raise ValueError(f"cost_limit_margin must be >= 0, got {cost_limit_margin}")
        self.cost_limit_margin = float(cost_limit_margin)
        if not isinstance(fisher_sub_sampling_factor, int) or fisher_sub_sampling_factor < 1:
            raise ValueError(f"fisher_sub_sampling_factor must be a positive integer, got {fisher_sub_sampling_factor!r}")
        self.fisher_sub_sampling_factor = fisher_sub_sampling_factor
        self.projection = projection
        self.recovery_kl_factor = recovery_kl_factor
        if _init_setup_model:
            self._setup_model()

    def train(self) -> None:
        """
        One PCPO update on the collected rollout: the projected policy step and the fit of the reward and cost
        critics (beside it in a second thread when they share no parameter, see :meth:`_critics_run_apart`).

        Replaces ``TRPO.train``. What differs: a second surrogate (cost) and its gradient, the projection of the
        reward step (:func:`~sb3_polco.algos.common.projection.pcpo_step`), the line-search acceptance rule, NaN /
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
        """The projected policy step on the whole batch ``data``, in chunks (see POLICY_CHUNK_SIZE); returns what
        :meth:`train` logs."""
        data = self._sub_sample(data)
        actions = data.actions.long().flatten() if isinstance(self.action_space, spaces.Discrete) else data.actions
        chunks = _chunks(len(actions))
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
            # TRPO (and FPO): no cost gradient and a satisfied constraint, so the step is the plain reward step
            # and the line search TRPO's (KL <= δ and reward improvement).
            cost_advantages, b = th.zeros_like(cost_advantages), -1.0
        surrogates = _Surrogates(data, actions, advantages, cost_advantages, episode_length, chunks)
        actor_params, g, a, reward_surrogate = self._surrogate_gradients(surrogates)

        # The Fisher matrix is averaged over every k-th state of the policy batch: the products with it are most of
        # the update's time, and a smaller sample suffices for the curvature (Schulman et al. use 10%).
        fisher_observations = _every(data.observations, self.fisher_sub_sampling_factor)
        if has_closed_form(self.policy):
            # Categorical actions: H v = Jᵀ diag(π) J v, no second-order graph (sb3_polco/algos/common/fisher.py).
            fisher_product = categorical_fisher_product(self.policy, actor_params, fisher_observations, self.cg_damping)
        else:
            # Other distributions: TRPO's Hessian of the mean KL, by a double backward pass.
            grad_kl = self._kl_gradient(actor_params, fisher_observations)
            fisher_product = partial(self.hessian_vector_product, actor_params, grad_kl)
        solve_fisher = partial(conjugate_gradient_solver, fisher_product, max_iter=self.cg_max_steps)
        direction = pcpo_step(g, a, b, self.target_kl, fisher_product, solve_fisher, projection=self.projection)
        if self.recovery_kl_factor is not None:
            direction = limit_recovery(direction, self.recovery_kl_factor * self.target_kl)

        accepted, kl_reached, n_backtracks = self._line_search(actor_params, direction, b, surrogates, old_distributions)
        return actor_params, direction, accepted, kl_reached, n_backtracks, logged_b, reward_surrogate, a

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
        return CostRolloutBufferSamples(_every(data.observations, k), *(tensor[::k] for tensor in data[1:]))

    def _surrogate_gradients(self, surrogates: "_Surrogates") -> tuple[list[nn.Parameter], th.Tensor, th.Tensor, float]:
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
                g = _flat([grad for grad in grads if grad is not None], actor_params)
                a = th.zeros_like(g)
            else:
                g += _flat(th.autograd.grad(reward, actor_params, retain_graph=self.constrained, allow_unused=True),
                           actor_params)
            if self.constrained:
                a += _flat(th.autograd.grad(cost, actor_params, allow_unused=True), actor_params)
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
        return _flat(grads, actor_params)

    def _line_search(
        self,
        actor_params: list[nn.Parameter],
        direction: PCPOStep,
        b: float,
        surrogates: "_Surrogates",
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

    def learn(
        self: SelfPCPO,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1,
        tb_log_name: str = "PCPO",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfPCPO:
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )
