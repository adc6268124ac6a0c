"""Fisher-vector products for the trust-region step, without a double backward pass.

TRPO (and sb3-contrib) multiply by the Fisher matrix H as the Hessian of the mean KL: a backward pass through
the gradient of the KL built with ``create_graph=True``. For a categorical policy the same matrix has a cheaper
closed form. With ``ℓ(θ) = log π_θ(·|s)`` the vector of log-probabilities of one state and ``J = ∂ℓ/∂θ``::

    H = E_s[ Jᵀ diag(π) J ]      (the Hessian of KL(π_old ‖ π_θ) at θ = θ_old, which is also the Fisher matrix)

so ``H v`` is one forward-mode product ``J v`` (dual numbers, ``torch.autograd.forward_ad``) and one reverse-mode
product ``Jᵀ u`` (a backward pass through a graph built once per update and reused by every conjugate-gradient
iteration). No second-order graph is built. The result equals the double-backward product up to float rounding
(``tests/test_fisher.py``); on the POLCO network it is 1.03-1.16x faster (``benchmarks/bench_update.py``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch as th
from stable_baselines3.common.distributions import CategoricalDistribution
from stable_baselines3.common.policies import ActorCriticPolicy
from torch import nn
from torch.autograd import forward_ad


def has_closed_form(policy: ActorCriticPolicy) -> bool:
    """Whether :func:`categorical_fisher_product` applies: the policy's actions are categorical, and it has no
    trainable recurrent layer (PyTorch's fused LSTM has no forward-mode derivative; the Constraint Fusion text
    encoder, or an interpreter trained with the policy, falls back to the double backward pass)."""
    if not isinstance(getattr(policy, "action_dist", None), CategoricalDistribution):
        return False
    return not any(
        isinstance(module, nn.RNNBase) and any(param.requires_grad for param in module.parameters())
        for module in policy.modules()
    )


def _log_probs(policy: ActorCriticPolicy, observations) -> th.Tensor:
    return policy.get_distribution(observations).distribution.logits  # normalised: log-probabilities (B, A)


def categorical_fisher_product(
    policy: ActorCriticPolicy,
    actor_params: Sequence[nn.Parameter],
    observations,
    damping: float,
) -> Callable[[th.Tensor], th.Tensor]:
    """
    ``v -> (H + damping · I) v`` for a categorical policy, H the Fisher matrix of the actor parameters at their
    current values, averaged over ``observations``.

    :param policy: an SB3 actor-critic policy with a categorical action distribution
    :param actor_params: the parameters of the policy step (the flat vector ``v`` is in their order)
    :param observations: the states the Fisher matrix is averaged over (tensor or dict of tensors)
    :param damping: Tikhonov damping added to the product (sb3-contrib's ``cg_damping``)
    :return: the product as a function of a flat vector
    """
    index_of = {id(param): i for i, param in enumerate(actor_params)}
    # Where each actor parameter sits (a tied parameter sits in several modules).
    slots = [(module, name, index_of[id(param)]) for module in policy.modules()
             for name, param in module._parameters.items() if param is not None and id(param) in index_of]
    if {index for *_, index in slots} != set(range(len(actor_params))):
        raise ValueError("categorical_fisher_product: some actor parameters are not parameters of the policy")
    shapes = [param.shape for param in actor_params]
    sizes = [param.numel() for param in actor_params]

    log_p = _log_probs(policy, observations)
    probs = log_p.detach().exp()
    n_states = log_p.shape[0]

    def jacobian_vector(vector: th.Tensor) -> th.Tensor:
        # Forward mode: the parameters are swapped for dual numbers for one forward pass, then put back (the very
        # Parameter objects, which the optimiser holds).
        tangents = [chunk.view(shape) for chunk, shape in zip(th.split(vector, sizes), shapes)]
        originals = [module._parameters[name] for module, name, _ in slots]
        with forward_ad.dual_level(), th.no_grad():
            try:
                for module, name, index in slots:
                    module._parameters[name] = forward_ad.make_dual(actor_params[index].detach(), tangents[index])
                tangent = forward_ad.unpack_dual(_log_probs(policy, observations)).tangent
            finally:
                for (module, name, _), original in zip(slots, originals):
                    module._parameters[name] = original
        return th.zeros_like(probs) if tangent is None else tangent

    def product(vector: th.Tensor) -> th.Tensor:
        weighted = probs * jacobian_vector(vector) / n_states
        grads = th.autograd.grad(log_p, actor_params, grad_outputs=weighted, retain_graph=True, allow_unused=True)
        flat = [(th.zeros_like(p) if g is None else g).reshape(-1) for p, g in zip(actor_params, grads)]
        return th.cat(flat) + damping * vector

    return product
