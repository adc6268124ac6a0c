"""The PCPO pitfalls of docs/DESIGN.md and docs/PCPO.md, checked inside ``PCPO.train`` (not only in the pure step).

Each test fails for a copy of PCPO that repeats the pitfall: the cost gradient ``a`` left in per-step units while
``b`` is per episode, a line search that insists on KL <= δ (cutting a recovery step short), and a line search that
ignores the cost check.
"""

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env
from torch.nn.utils import parameters_to_vector, vector_to_parameters

import sb3_polco.algos.pcpo.pcpo as pcpo_module
from sb3_polco.algos import PCPO
from sb3_polco.algos.common.buffers import index_observations
from sb3_polco.algos.common.projection import PCPOStep
from sb3_polco.algos.common.surrogates import Surrogates, policy_chunks
from sb3_polco.algos.common.testing_envs import RiskyBanditEnv

HORIZON = 10  # episode length: a per-step `a` is 10x too small against a per-episode `b`


def _infeasible_model(**kwargs) -> PCPO:
    """A bandit whose random initial policy spends about 5 per episode against a limit of 0.5 (b ≈ +4.5)."""
    env = make_vec_env(RiskyBanditEnv, n_envs=4, seed=0, env_kwargs=dict(horizon=HORIZON, cost_limit=0.5))
    return PCPO("MlpPolicy", env, n_steps=100, batch_size=100, cost_limit=0.5, seed=0, n_critic_updates=1,
                policy_kwargs=dict(net_arch=[16]), **kwargs)


def _record_one_update(model: PCPO, monkeypatch) -> dict:
    """Run one update; record θ_k and the actor parameters, b, and the PCPO direction train() computed."""
    seen: dict = {}
    surrogate_gradients = model._surrogate_gradients

    def record_gradients(surrogates):
        actor_params, g, a, reward = surrogate_gradients(surrogates)
        seen.update(actor_params=actor_params, theta=parameters_to_vector(actor_params).detach().clone())
        return actor_params, g, a, reward

    def record_step(g, a, b, *args, **kwargs):
        direction = pcpo_step(g, a, b, *args, **kwargs)
        seen.update(b=b, direction=direction)
        return direction

    pcpo_step = pcpo_module.pcpo_step
    monkeypatch.setattr(model, "_surrogate_gradients", record_gradients)
    monkeypatch.setattr(pcpo_module, "pcpo_step", record_step)
    model.learn(model.n_steps * model.n_envs)
    return seen


def _episode_cost_surrogate(model: PCPO) -> th.Tensor:
    """The cost surrogate in per-episode units, computed here from the buffer and the finished episodes:
    mean episode length × mean over the batch of (centred cost advantage × probability ratio)."""
    data = next(iter(model.rollout_buffer.get(batch_size=None)))
    lengths = [episode.length for episode in model._ep_cost_tracker.rollout_episodes]
    distribution = model.policy.get_distribution(data.observations)
    ratio = th.exp(distribution.log_prob(data.actions.long().flatten()) - data.old_log_prob)
    centred = data.cost_advantages - data.cost_advantages.mean()
    return float(np.mean(lengths)) * (centred * ratio).mean()


def test_the_projected_step_lands_on_the_per_episode_constraint(monkeypatch):
    """Infeasible, KL projection: the step d satisfies the linearised constraint b + ∇S·d = 0, with S the cost
    surrogate in the units of b (per episode). With `a` in per-step units the step would overshoot 10x."""
    model = _infeasible_model(target_kl=1e-3, recovery_kl_factor=None)
    seen = _record_one_update(model, monkeypatch)
    assert seen["b"] > 1.0 and seen["direction"].nu > 0.0  # infeasible: the projection is active
    vector_to_parameters(seen["theta"], seen["actor_params"])
    surrogate = _episode_cost_surrogate(model)
    grads = th.autograd.grad(surrogate, seen["actor_params"], allow_unused=True)
    gradient = th.cat([(th.zeros_like(p) if g is None else g).flatten() for p, g in zip(seen["actor_params"], grads)])
    predicted_change = (gradient @ seen["direction"].step).item()
    assert predicted_change == pytest.approx(-seen["b"], rel=0.05)


def test_a_recovery_step_may_go_beyond_the_trust_region(monkeypatch):
    """Far above the limit the projection needs a KL above δ (bound δ + b²/(2aᵀH⁻¹a)); the line search must take
    it, not shrink it back into δ."""
    model = _infeasible_model(target_kl=1e-4)
    seen = _record_one_update(model, monkeypatch)
    assert seen["direction"].kl_bound > 2 * model.target_kl
    logged = model.logger.name_to_value  # train()'s records of this (last) update
    assert logged["train/step_accepted"] == 1.0
    assert logged["train/kl"] > model.target_kl


def test_the_line_search_rejects_a_cost_increase_when_infeasible(monkeypatch):
    """A step that raises the cost surrogate while infeasible is refused (every backtrack raises it too), even
    inside the KL bound and with the projection active."""
    model = _infeasible_model(target_kl=1e-3)
    seen = _record_one_update(model, monkeypatch)
    actor_params = seen["actor_params"]
    vector_to_parameters(seen["theta"], actor_params)
    surrogate = _episode_cost_surrogate(model)
    grads = th.autograd.grad(surrogate, actor_params, allow_unused=True)
    uphill = th.cat([(th.zeros_like(p) if g is None else g).flatten() for p, g in zip(actor_params, grads)])
    uphill = 1e-2 * uphill / uphill.norm()
    direction = PCPOStep(step=uphill, eta=1.0, nu=1.0, kl_bound=1.0, predicted_kl=0.0, guard="")

    data = next(iter(model.rollout_buffer.get(batch_size=None)))
    actions = data.actions.long().flatten()
    chunks = policy_chunks(len(actions))
    with th.no_grad():
        old = [model.policy.get_distribution(index_observations(data.observations, c)) for c in chunks]
    lengths = [episode.length for episode in model._ep_cost_tracker.rollout_episodes]
    centred = data.cost_advantages - data.cost_advantages.mean()
    surrogates = Surrogates(data, actions, data.advantages, centred, float(np.mean(lengths)), chunks)
    accepted, kl, _ = model._line_search(actor_params, direction, seen["b"], surrogates, old)
    assert not accepted and kl == 0.0
    assert th.equal(parameters_to_vector(actor_params), seen["theta"])  # the old policy is kept
