"""The enumerated-support NNLS against scipy, and the friction pyramid by construction."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize

from blindjax.contact.nnls import cone_rays, nnls


def random_problems(rng, n, k, cond, m=6):
    """n problems A (n, m, k) with singular values spread log-evenly over [1/cond, 1]."""
    a = rng.normal(size=(n, m, k))
    if cond > 1:
        u, s, vt = np.linalg.svd(a, full_matrices=False)
        s = np.broadcast_to(np.logspace(0, -np.log10(cond), s.shape[-1]), s.shape)
        a = np.einsum("nij,nj,njk->nik", u, s, vt)
    return a, rng.normal(size=(n, m))


def scipy_nnls(a, b):
    out = [scipy.optimize.nnls(ai, bi, maxiter=10_000) for ai, bi in zip(a, b)]
    return np.stack([x for x, _ in out]), np.array([r ** 2 for _, r in out])


@pytest.mark.parametrize("k", [4, 8])
@pytest.mark.parametrize("cond", [1.0, 1e3, 1e6])
def test_matches_scipy_on_well_and_ill_conditioned_problems(x64, k, cond):
    a, b = random_problems(np.random.default_rng(k + int(np.log10(cond))), 200, k, cond)
    alpha, cost = jax.jit(nnls)(a, b)
    alpha, cost = np.asarray(alpha), np.asarray(cost)
    want_alpha, want_cost = scipy_nnls(a, b)
    scale = np.sum(b ** 2, axis=-1)
    np.testing.assert_array_less(np.abs(cost - want_cost), 1e-6 * scale)
    assert np.all(alpha >= 0)
    np.testing.assert_allclose(cost, np.sum((np.einsum("nij,nj->ni", a, alpha) - b) ** 2, -1),
                               rtol=1e-9, atol=1e-12)
    # The fitted vector is always unique; alpha only where A has full column rank (k <= m).
    fit, want_fit = np.einsum("nij,nj->ni", a, alpha), np.einsum("nij,nj->ni", a, want_alpha)
    np.testing.assert_array_less(np.linalg.norm(fit - want_fit, axis=-1), 1e-6 * np.sqrt(scale))
    if k <= 6:
        tol = 1e-6 * (1 + np.abs(want_alpha).max(axis=-1, keepdims=True))
        assert np.all(np.abs(alpha - want_alpha) < tol), np.abs(alpha - want_alpha).max()


@pytest.mark.parametrize("k", [4, 8])
def test_float32_matches_scipy_on_well_conditioned_problems(k):
    a, b = random_problems(np.random.default_rng(10 + k), 200, k, 10.0)
    _, cost = jax.jit(nnls)(a.astype(np.float32), b.astype(np.float32))
    assert cost.dtype == jnp.float32
    _, want_cost = scipy_nnls(a, b)
    np.testing.assert_array_less(np.abs(np.asarray(cost) - want_cost), 1e-5 * np.sum(b ** 2, -1))


def test_dependent_and_zero_columns_match_scipy(x64):
    rng = np.random.default_rng(3)
    a, b = random_problems(rng, 100, 4, 1.0)
    a[:, :, 2] = 2.0 * a[:, :, 0]  # a duplicated direction
    a[:50, :, 3] = 0.0  # a zero column
    _, cost = nnls(a, b)
    _, want_cost = scipy_nnls(a, b)
    np.testing.assert_allclose(np.asarray(cost), want_cost, rtol=1e-9, atol=1e-12)


def test_b_inside_the_cone_is_fitted_exactly_with_its_own_coefficients(x64):
    rng = np.random.default_rng(4)
    a, _ = random_problems(rng, 50, 4, 1.0)
    alpha0 = rng.uniform(0.1, 2.0, size=(50, 4))
    alpha, cost = nnls(a, np.einsum("nij,nj->ni", a, alpha0))
    np.testing.assert_allclose(np.asarray(alpha), alpha0, atol=1e-9)
    np.testing.assert_array_less(np.asarray(cost), 1e-18)


def test_b_opposing_every_column_gives_zero_alpha():
    rng = np.random.default_rng(5)
    a = np.abs(rng.normal(size=(20, 6, 4)))
    b = -np.abs(rng.normal(size=(20, 6)))  # Aᵀb < 0: no non-negative step reduces the cost
    alpha, cost = nnls(a, b)
    np.testing.assert_array_equal(np.asarray(alpha), 0.0)
    np.testing.assert_allclose(np.asarray(cost), np.sum(b ** 2, -1), rtol=1e-6)


def test_vmap_gives_the_batched_answer():
    a, b = random_problems(np.random.default_rng(6), 16, 4, 1.0)
    a, b = a.astype(np.float32), b.astype(np.float32)
    alpha, cost = nnls(a, b)
    v_alpha, v_cost = jax.vmap(nnls)(a, b)
    np.testing.assert_allclose(np.asarray(v_alpha), np.asarray(alpha), rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(np.asarray(v_cost), np.asarray(cost), rtol=1e-6, atol=1e-6)


def test_non_finite_input_gives_a_non_finite_cost():
    a, b = random_problems(np.random.default_rng(7), 3, 4, 1.0)
    a[0, 2, 1], b[1, 3] = np.nan, np.inf
    _, cost = nnls(a, b)
    assert np.isnan(cost[0]) and not np.isfinite(cost[1]) and np.isfinite(cost[2])


def test_nnls_rejects_too_many_columns_and_mismatched_shapes():
    with pytest.raises(ValueError, match="k <= 8"):
        nnls(np.ones((6, 9)), np.ones(6))
    with pytest.raises(ValueError, match=r"\(\.\.\., m, k\)"):
        nnls(np.ones((6, 4)), np.ones(5))


@pytest.mark.parametrize("k", [3, 4, 8])
@pytest.mark.parametrize("mu", [0.0, 0.4, 1.0])
def test_cone_rays_open_at_atan_mu_evenly_about_the_inward_normal(k, mu):
    rng = np.random.default_rng(k)
    normal = rng.normal(size=(5, 3)) * 3.0  # outward, not unit
    rays = np.asarray(cone_rays(normal, mu, k), np.float64)
    assert rays.shape == (5, k, 3)
    np.testing.assert_allclose(np.linalg.norm(rays, axis=-1), 1.0, atol=1e-6)
    axis = -normal / np.linalg.norm(normal, axis=-1, keepdims=True)
    cos_axis = np.einsum("nkc,nc->nk", rays, axis)
    np.testing.assert_allclose(np.arccos(np.clip(cos_axis, -1, 1)), np.arctan(mu), atol=1e-3)
    if mu > 0:
        tangent = rays - cos_axis[..., None] * axis[:, None, :]
        tangent /= np.linalg.norm(tangent, axis=-1, keepdims=True)
        nxt = np.roll(tangent, -1, axis=1)
        np.testing.assert_allclose(np.sum(tangent * nxt, -1), np.cos(2 * np.pi / k), atol=1e-5)
        turn = np.einsum("nkc,nc->nk", np.cross(tangent, nxt), axis)  # same sense all round
        np.testing.assert_allclose(turn, np.sin(2 * np.pi / k), atol=1e-5)


def test_cone_rays_along_a_coordinate_axis():
    rays = np.asarray(cone_rays(jnp.array([0.0, 0.0, 1.0]), 0.4, 4))
    np.testing.assert_allclose(rays[:, 2], -1 / np.sqrt(1 + 0.4 ** 2), atol=1e-6)


def test_cone_rays_reject_bad_k_and_mu():
    with pytest.raises(ValueError, match="3 <= k <= 8"):
        cone_rays(np.ones(3), 0.4, 2)
    with pytest.raises(ValueError, match="3 <= k <= 8"):
        cone_rays(np.ones(3), 0.4, 9)
    with pytest.raises(ValueError, match="mu >= 0"):
        cone_rays(np.ones(3), -0.1, 4)
    with pytest.raises(ValueError, match=r"\(\.\.\., 3\)"):
        cone_rays(np.ones(2), 0.4, 4)
