"""The PCPO direction (pcpo_step) against a brute-force solution of the same two quadratic programs.

Step 1 (reward step):  maximise gᵀd  subject to  ½ dᵀHd <= δ
Step 2 (projection):   minimise ½ (d − d_r)ᵀ L (d − d_r)  subject to  aᵀd + b <= 0,   L = H ("kl") or I ("l2")

The brute force is a zooming grid search over feasible points: it knows nothing of the closed form.
"""

import itertools
from functools import partial

import numpy as np
import pytest
import torch as th
from sb3_contrib.common.utils import conjugate_gradient_solver

from sb3_polco.algos.common.projection import limit_recovery, pcpo_step

DELTA = 0.01


def grid_minimize(objective, center, half_width, points=101, zooms=12):
    """Minimise a smooth ``objective`` over a grid around ``center``, zooming in on the best point each round."""
    center = np.atleast_1d(np.asarray(center, dtype=np.float64))
    half_width = np.atleast_1d(np.asarray(half_width, dtype=np.float64))
    for _ in range(zooms):
        axes = [np.linspace(c - w, c + w, points) for c, w in zip(center, half_width, strict=True)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(center))
        center = grid[np.argmin(objective(grid))]
        half_width = 3.0 * half_width / (points - 1)
    return center


def sphere(angles):
    """Points of the unit sphere in dimension ``angles.shape[1] + 1`` (hyperspherical coordinates)."""
    n, k = angles.shape
    points = np.ones((n, k + 1))
    for i in range(k):
        points[:, i] *= np.cos(angles[:, i])
        points[:, i + 1 :] *= np.sin(angles[:, i])[:, None]
    return points


def brute_force_pcpo(g, a, b, H, delta, projection):
    """Both steps by grid search (float64 numpy), using only that each optimum lies on its constraint boundary."""
    dim = len(g)
    # Step 1: a linear objective on the ellipse ½ dᵀHd <= δ is maximised on its boundary,
    # d = sqrt(2δ) H^{-1/2} u with u on the unit sphere: search over the sphere's angles.
    eigenvalues, eigenvectors = np.linalg.eigh(H)
    H_inv_sqrt = eigenvectors @ np.diag(eigenvalues**-0.5) @ eigenvectors.T
    on_ellipse = lambda angles: np.sqrt(2 * delta) * sphere(angles) @ H_inv_sqrt.T  # noqa: E731
    angles = grid_minimize(lambda t: -(on_ellipse(t) @ g), np.full(dim - 1, np.pi / 2), np.full(dim - 1, np.pi))
    reward_step = on_ellipse(angles[None])[0]

    # Step 2: if d_r is feasible it is the projection; otherwise the optimum lies on the hyperplane aᵀd + b = 0,
    # d = p0 + N t with N a basis of a's orthogonal complement: search over t.
    if a @ reward_step + b <= 0:
        return reward_step, reward_step
    L = H if projection == "kl" else np.eye(dim)
    p0 = -b * a / (a @ a)
    basis = np.linalg.svd(a[None])[2][1:].T  # (dim, dim - 1), orthonormal, orthogonal to a
    on_plane = lambda t: p0 + t @ basis.T  # noqa: E731
    distance = lambda d: 0.5 * np.einsum("ni,ij,nj->n", d - reward_step, L, d - reward_step)  # noqa: E731
    t0 = basis.T @ (reward_step - p0)
    span = 2.0 * (np.linalg.norm(reward_step - p0) + 1e-3) * np.sqrt(np.linalg.cond(L))
    t = grid_minimize(lambda t: distance(on_plane(t)), t0, np.full(dim - 1, span))
    return reward_step, on_plane(t[None])[0]


def random_problem(seed, dim, case):
    """A random SPD H and gradients g, a, with b chosen for the case asked for."""
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.normal(size=(dim, dim)))
    H = q @ np.diag(rng.uniform(0.5, 3.0, size=dim)) @ q.T
    g = rng.normal(size=dim)
    a = rng.normal(size=dim)
    reward_step = np.sqrt(2 * DELTA / (g @ np.linalg.solve(H, g))) * np.linalg.solve(H, g)
    a_dr = a @ reward_step
    if case == "inactive":  # feasible, and the reward step keeps it feasible: no projection
        b = -abs(a_dr) - 0.05
    elif case == "active":  # feasible, but the reward step would violate the linearised constraint
        if a_dr < 0:
            a = -a
        b = -0.5 * abs(a_dr)
    else:  # infeasible: b > 0
        b = 0.05 + abs(a_dr)
    return H, g, a, b


def run_pcpo_step(H, g, a, b, projection, use_cg=False):
    H_t = th.tensor(H, dtype=th.float64)
    fisher_product = lambda v: H_t @ v  # noqa: E731
    if use_cg:
        solve = partial(conjugate_gradient_solver, fisher_product, max_iter=50, residual_tol=1e-20)
    else:
        solve = lambda v: th.linalg.solve(H_t, v)  # noqa: E731
    return pcpo_step(
        th.tensor(g, dtype=th.float64),
        th.tensor(a, dtype=th.float64),
        float(b),
        DELTA,
        fisher_product,
        solve,
        projection=projection,
    )


@pytest.mark.parametrize(
    "projection,case,dim,seed",
    list(itertools.product(["kl", "l2"], ["inactive", "active", "infeasible"], [2, 3], [0, 1, 2])),
)
def test_pcpo_step_matches_brute_force(projection, case, dim, seed):
    H, g, a, b = random_problem(seed, dim, case)
    result = run_pcpo_step(H, g, a, b, projection)
    step = result.step.numpy()
    _, expected = brute_force_pcpo(g, a, b, H, DELTA, projection)

    scale = np.linalg.norm(expected) + 1e-3
    assert np.linalg.norm(step - expected) / scale < 2e-3, (step, expected)
    assert result.guard == ""
    if case == "inactive":
        assert result.nu == 0.0
    else:
        assert result.nu > 0.0
        # The projected step lies on the linearised constraint boundary.
        assert a @ step + b == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("projection", ["kl", "l2"])
def test_reward_step_is_the_trust_region_maximiser(projection):
    """Without a binding constraint the step is η H⁻¹g, the maximiser of gᵀd on the KL ellipse (not η H·H⁻¹g)."""
    H, g, a, b = random_problem(7, 3, "inactive")
    result = run_pcpo_step(H, g, a, b, projection)
    expected, _ = brute_force_pcpo(g, a, b, H, DELTA, projection)
    np.testing.assert_allclose(result.step.numpy(), expected, rtol=2e-3, atol=1e-5)
    assert 0.5 * result.step.numpy() @ H @ result.step.numpy() == pytest.approx(DELTA, rel=1e-6)


@pytest.mark.parametrize("projection", ["kl", "l2"])
@pytest.mark.parametrize("seed", range(5))
def test_kl_bound_when_infeasible(projection, seed):
    """The line search may accept up to kl_bound, which covers the quadratic KL of the projected step."""
    H, g, a, b = random_problem(seed, 4, "infeasible")
    result = run_pcpo_step(H, g, a, b, projection)
    step = result.step.numpy()
    quadratic_kl = 0.5 * step @ H @ step
    assert result.kl_bound >= quadratic_kl - 1e-12
    assert result.kl_bound > DELTA  # recovery needs more than the trust region here
    if projection == "kl":
        s = a @ np.linalg.solve(H, a)
        assert result.kl_bound == pytest.approx(DELTA + b**2 / (2 * s))
        d_r = np.sqrt(2 * DELTA / (g @ np.linalg.solve(H, g))) * np.linalg.solve(H, g)
        assert quadratic_kl == pytest.approx(DELTA + (b**2 - (a @ d_r) ** 2) / (2 * s))


@pytest.mark.parametrize("projection", ["kl", "l2"])
def test_conjugate_gradient_gives_the_same_step(projection):
    H, g, a, b = random_problem(3, 5, "infeasible")
    exact = run_pcpo_step(H, g, a, b, projection).step
    with_cg = run_pcpo_step(H, g, a, b, projection, use_cg=True).step
    th.testing.assert_close(with_cg, exact, rtol=1e-6, atol=1e-9)


def test_guards():
    H = th.eye(3, dtype=th.float64)
    fisher_product = lambda v: H @ v  # noqa: E731
    solve = lambda v: v  # noqa: E731
    g = th.tensor([1.0, 0.0, 0.0], dtype=th.float64)
    a = th.tensor([0.0, 1.0, 0.0], dtype=th.float64)
    zero = th.zeros(3, dtype=th.float64)

    # Non-finite inputs: no step, and say why.
    for bad_g, bad_a, bad_b in [(g * float("nan"), a, 0.0), (g, a * float("inf"), 0.0), (g, a, float("nan"))]:
        result = pcpo_step(bad_g, bad_a, bad_b, DELTA, fisher_product, solve)
        assert result.guard and not result.step.any()

    # Vanishing reward gradient, feasible: nothing to do.
    result = pcpo_step(zero, a, -1.0, DELTA, fisher_product, solve)
    assert result.guard == "" and result.eta == 0.0 and not result.step.any()

    # Vanishing reward gradient, infeasible: a pure recovery step onto the constraint boundary.
    result = pcpo_step(zero, a, 0.3, DELTA, fisher_product, solve)
    assert result.nu > 0 and a @ result.step + 0.3 == pytest.approx(0.0)

    # Vanishing cost gradient: the cost cannot be changed locally, keep the reward step.
    result = pcpo_step(g, zero, 0.3, DELTA, fisher_product, solve)
    assert result.nu == 0.0
    th.testing.assert_close(result.step, np.sqrt(2 * DELTA) * g)

    with pytest.raises(ValueError, match="projection"):
        pcpo_step(g, a, 0.0, DELTA, fisher_product, solve, projection="l1")  # type: ignore[arg-type]


@pytest.mark.parametrize("projection", ["kl", "l2"])
def test_predicted_kl_is_the_quadratic_kl_of_the_step(projection):
    for case in ["inactive", "active", "infeasible"]:
        H, g, a, b = random_problem(11, 4, case)
        result = run_pcpo_step(H, g, a, b, projection)
        step = result.step.numpy()
        assert result.predicted_kl == pytest.approx(0.5 * step @ H @ step, rel=1e-9)


def test_limit_recovery_shortens_long_steps_along_the_same_direction():
    H, g, a, b = random_problem(0, 3, "infeasible")
    H, b = 10.0 * H, 5.0  # a large violation that a small cost gradient (in the H⁻¹ norm) cannot fix within δ
    result = run_pcpo_step(H, g, a, b, "kl")
    assert result.kl_bound > 10 * DELTA
    limited = limit_recovery(result, 10 * DELTA)
    step = limited.step.numpy()
    assert limited.kl_bound == 10 * DELTA
    assert 0.5 * step @ H @ step == pytest.approx(10 * DELTA, rel=1e-9)
    np.testing.assert_allclose(step / np.linalg.norm(step), result.step.numpy() / np.linalg.norm(result.step.numpy()))
    # Within the limit: unchanged.
    assert limit_recovery(result, 2 * result.kl_bound) is result
