"""The PCPO update direction as a pure function (Yang et al. 2020, https://arxiv.org/abs/2010.03152, eq. 6-7).

Notation (docs/DESIGN.md, "PCPO"). θ are the actor parameters, H the (damped) Fisher matrix, δ the trust region:

* ``g`` gradient of the reward surrogate (to be *maximised*),
* ``a`` gradient of the cost surrogate J_C (to be kept ``<= h``),
* ``b = J_C(π_k) − h``, in the same units as ``a`` (the caller decides which; PCPO uses per-episode units).

Step 1, reward improvement (TRPO's step, the maximiser of gᵀd subject to ½ dᵀHd <= δ)::

    x = H⁻¹g,   η = sqrt(2δ / gᵀx),   d_r = η x

Step 2, projection of θ_k + d_r onto the half-space {θ : aᵀ(θ − θ_k) + b <= 0} in the norm of L
(L = H: "kl" projection, L = I: "l2" projection)::

    ν = max(0, (aᵀd_r + b) / (aᵀL⁻¹a)),   d = d_r − ν L⁻¹a

Both steps only need matrix-free products with H (conjugate gradient), so this module takes H as callables and is
tested against explicit matrices.
"""

import math
from collections.abc import Callable
from typing import Literal, NamedTuple

import torch as th

Projection = Literal["kl", "l2"]
PROJECTIONS = ("kl", "l2")


class PCPOStep(NamedTuple):
    """Result of :func:`pcpo_step`.

    :param step: the parameter change ``θ_{k+1} − θ_k`` (zeros when a guard fired)
    :param eta: reward step size η (0 when the reward gradient vanishes)
    :param nu: projection coefficient ν >= 0 (0 when the reward step already satisfies the linearised constraint)
    :param kl_bound: KL divergence the line search may accept for this step: δ, or more when the policy is
        infeasible and the projection has to move further than the trust region to reach the constraint set
    :param predicted_kl: KL of the step under the quadratic model ½ dᵀHd
    :param guard: empty, or why no step is proposed (non-finite inputs or result)
    """

    step: th.Tensor
    eta: float
    nu: float
    kl_bound: float
    predicted_kl: float
    guard: str


def pcpo_step(
    g: th.Tensor,
    a: th.Tensor,
    b: float,
    target_kl: float,
    fisher_product: Callable[[th.Tensor], th.Tensor],
    solve_fisher: Callable[[th.Tensor], th.Tensor],
    projection: Projection = "kl",
    eps: float = 1e-8,
) -> PCPOStep:
    """
    One PCPO direction: the TRPO reward step, then its projection onto the linearised cost constraint.

    :param g: flat gradient of the reward surrogate (ascent direction)
    :param a: flat gradient of the cost surrogate J_C, in the same units as ``b``
    :param b: constraint value at the current policy, ``J_C(π_k) − h`` (> 0: infeasible)
    :param target_kl: trust region δ
    :param fisher_product: ``v ↦ H v``
    :param solve_fisher: ``v ↦ H⁻¹ v`` (conjugate gradient in practice)
    :param projection: ``"kl"`` (L = H, the paper's default) or ``"l2"`` (L = I)
    :param eps: threshold under which gᵀH⁻¹g or aᵀL⁻¹a count as zero (vanishing gradient)
    :return: the step and the quantities to log
    """
    if projection not in PROJECTIONS:
        raise ValueError(f"projection must be one of {PROJECTIONS}, got {projection!r}")
    no_step = th.zeros_like(g)
    if not (th.isfinite(g).all() and th.isfinite(a).all() and math.isfinite(b)):
        return PCPOStep(no_step, 0.0, 0.0, target_kl, 0.0, "non-finite gradient or constraint value")

    # Step 1: reward step d_r = η H⁻¹g. (Not H·(H⁻¹g): that is ≈ g, a plain gradient step.)
    x = solve_fisher(g)
    g_x = float(g @ x)
    eta = math.sqrt(2.0 * target_kl / g_x) if g_x > eps else 0.0
    reward_step = eta * x

    # Step 2: projection. The constraint linearised at θ_k is aᵀd + b <= 0; it is violated by d_r iff aᵀd_r + b > 0.
    violation = float(a @ reward_step) + b
    nu, kl_bound = 0.0, target_kl
    step = reward_step
    predicted_kl = 0.5 * eta**2 * g_x  # = δ, or 0 without a reward step
    if violation > 0.0:
        l_inv_a = solve_fisher(a) if projection == "kl" else a
        a_l_inv_a = float(a @ l_inv_a)
        if a_l_inv_a > eps:  # otherwise the cost cannot be changed locally: keep the reward step
            nu = violation / a_l_inv_a
            step = reward_step - nu * l_inv_a
            if projection == "kl":
                # ½ dᵀHd with d = d_r − ν H⁻¹a and ν aᵀH⁻¹a = aᵀd_r + b, in closed form.
                predicted_kl = predicted_kl + (b**2 - float(a @ reward_step) ** 2) / (2.0 * a_l_inv_a)
            else:
                predicted_kl = 0.5 * float(step @ fisher_product(step))
            if b > 0.0:
                # Infeasible: reaching the constraint set may need more than δ. With L = H the KL of the projected
                # step is bounded by δ + b² / (2 aᵀH⁻¹a) (docs/DESIGN.md, "PCPO"); with L = I there is no closed form, so the
                # bound is the quadratic KL of the step itself.
                kl_bound = target_kl + b**2 / (2.0 * a_l_inv_a) if projection == "kl" else max(target_kl, predicted_kl)

    if not (th.isfinite(step).all() and math.isfinite(kl_bound) and math.isfinite(predicted_kl)):
        return PCPOStep(no_step, eta, nu, target_kl, 0.0, "non-finite step")
    return PCPOStep(step, eta, nu, kl_bound, predicted_kl, "")


def limit_recovery(direction: PCPOStep, max_kl: float) -> PCPOStep:
    """
    Shrink a step whose KL bound exceeds ``max_kl`` so that its quadratic KL is at most ``max_kl``.

    Not part of the paper: a safety valve for infeasible updates. The linearised constraint can ask for a step far
    outside the region where the linearisation holds (large b, small aᵀH⁻¹a, e.g. a near-deterministic policy),
    and taking it can collapse the policy. The direction is kept, only its length changes.

    :param direction: result of :func:`pcpo_step`
    :param max_kl: largest KL bound to accept (>= the trust region δ)
    :return: the same direction, scaled, with ``kl_bound = max_kl``; unchanged if its bound is within ``max_kl``
    """
    if direction.kl_bound <= max_kl:
        return direction
    scale = min(1.0, math.sqrt(max_kl / direction.predicted_kl)) if direction.predicted_kl > 0 else 1.0
    return direction._replace(step=scale * direction.step, kl_bound=max_kl, predicted_kl=direction.predicted_kl * scale**2)
