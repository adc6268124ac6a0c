"""The closed-form categorical Fisher-vector product against TRPO's double-backward Hessian of the KL."""

import copy

import pytest
import torch as th
from stable_baselines3.common.distributions import kl_divergence

from sb3_polco import PCPO
from sb3_polco.algos.common.fisher import categorical_fisher_product, has_closed_form
from sb3_polco.envs import HazardWorldVecEnv


def _model_and_batch(policy="PolcoPolicy", n=64):
    env = HazardWorldVecEnv("budgetary", 4, seed=0)
    kwargs = dict(ground_truth=True) if policy == "PolcoPolicy" else {}
    model = PCPO(policy, env, n_steps=n // 4, batch_size=n, seed=0, policy_kwargs=kwargs)
    obs = env.reset()
    for _ in range(3):  # a few steps so the costs and masks are not all zero
        obs, *_ = model.env.step(env.action_space.sample()[None].repeat(4, 0))
    obs = model.env.reset()
    # A batch of real (wrapped) observations: reset + random steps.
    batch = [obs]
    for _ in range(n // 4 - 1):
        obs, *_ = model.env.step([env.action_space.sample() for _ in range(4)])
        batch.append(obs)
    observations = {key: th.as_tensor(th.from_numpy(__import__("numpy").concatenate([b[key] for b in batch])))
                    for key in batch[0]}
    return model, observations


def test_closed_form_applies_to_feed_forward_categorical_policies_only():
    assert has_closed_form(_model_and_batch("PolcoPolicy", n=16)[0].policy)
    # The Constraint Fusion text LSTM has no forward-mode derivative in PyTorch.
    assert not has_closed_form(_model_and_batch("CFPolicy", n=16)[0].policy)


def test_closed_form_matches_double_backward():
    th.manual_seed(0)
    model, obs = _model_and_batch()
    policy_net = model.policy
    # Move away from the initial (near-uniform) policy, so the Fisher matrix is not degenerate.
    with th.no_grad():
        for param in policy_net.parameters():
            param.add_(0.3 * th.randn_like(param))
    with th.no_grad():
        old = copy.copy(policy_net.get_distribution(obs))
    kl = kl_divergence(policy_net.get_distribution(obs), old).mean()
    trainable = [param for param in policy_net.parameters() if param.requires_grad]
    params = [param for param, grad in zip(trainable, th.autograd.grad(kl, trainable, retain_graph=True, allow_unused=True))
              if grad is not None]
    grad_kl = model._kl_gradient(params, obs)
    g = th.zeros(sum(param.numel() for param in params))
    damping = 0.1
    closed_form = categorical_fisher_product(policy_net, params, obs, damping)
    for seed in range(3):
        vector = th.randn(g.shape, generator=th.Generator().manual_seed(seed))
        expected = model.hessian_vector_product(params, grad_kl, vector) - model.cg_damping * vector + damping * vector
        got = closed_form(vector)
        assert ((got - expected).norm() / expected.norm()).item() < 1e-4
    # The product must depend on the states: half the batch gives a different matrix.
    half = {key: value[::2] for key, value in obs.items()}
    other = categorical_fisher_product(policy_net, params, half, damping)(vector)
    assert ((other - got).norm() / got.norm()).item() > 1e-2


def test_closed_form_rejects_foreign_parameters():
    model, obs = _model_and_batch()
    with pytest.raises(ValueError, match="not parameters of the policy"):
        categorical_fisher_product(model.policy, [th.nn.Parameter(th.zeros(3))], obs, 0.1)


def test_fisher_sub_sampling_is_validated_and_learns():
    env = HazardWorldVecEnv("budgetary", 4, seed=0)
    with pytest.raises(ValueError, match="fisher_sub_sampling_factor"):
        PCPO("PolcoPolicy", env, fisher_sub_sampling_factor=0, policy_kwargs=dict(ground_truth=True))
    model = PCPO("PolcoPolicy", env, n_steps=16, batch_size=64, fisher_sub_sampling_factor=4, seed=0,
                 policy_kwargs=dict(ground_truth=True))
    before = th.nn.utils.parameters_to_vector(model.policy.action_net.parameters()).clone()
    model.learn(2 * 64)
    after = th.nn.utils.parameters_to_vector(model.policy.action_net.parameters())
    assert model._n_updates == 2
    assert not th.allclose(before, after)


def test_products_leave_the_policy_parameters_in_place():
    # The optimiser holds the policy's Parameter objects; the Fisher products must not replace them.
    model, obs = _model_and_batch(n=16)
    policy = model.policy
    before = dict(policy.named_parameters())
    params = [param for param in policy.parameters() if param.requires_grad]
    product = categorical_fisher_product(policy, params, obs, 0.1)
    product(th.ones(sum(param.numel() for param in params)))
    after = dict(policy.named_parameters())
    assert all(after[name] is param for name, param in before.items())
    assert all(isinstance(param, th.nn.Parameter) for param in after.values())
