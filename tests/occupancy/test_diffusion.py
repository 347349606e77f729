"""The diffusion sampler against the Gaussian closed form, and the diffusion predictor's
known-region guarantee, guidance and keys."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import nnx

from blindjax.errors import ConfigError
from blindjax.occupancy.diffusion import (
    Denoiser,
    DiffusionConfig,
    alpha_sigma,
    diffusion_loss,
    dpm_solver_2m,
    lambda_of,
    sample_estimate,
)
from blindjax.occupancy.unet import UNetConfig

TINY = DiffusionConfig(unet=UNetConfig(in_channels=4, widths=(4, 4, 4, 4), kernels=(3, 3, 3),
                                       n_points=1, temb_dim=4))
MU, S = 0.3, 0.5


def _exact_denoiser(x, lam):
    """E[x0 | x_t] for x0 ~ N(MU, S^2) (FACTS.md)."""
    a, s = alpha_sigma(lam)
    return MU + a * S * S * (x - a * MU) / (a * a * S * S + s * s)


def _flow_endpoint(x_T, lam_T, lam_end):
    """The probability-flow ODE keeps (x_t - a_t MU) / sqrt(v_t) constant."""
    a_T, s_T = alpha_sigma(lam_T)
    a_e, s_e = alpha_sigma(lam_end)
    v_T, v_e = a_T ** 2 * S * S + s_T ** 2, a_e ** 2 * S * S + s_e ** 2
    return a_e * MU + np.sqrt(v_e) * (x_T - a_T * MU) / np.sqrt(v_T)


def test_vp_schedule_is_variance_preserving_with_lambda_the_log_snr():
    lam = jnp.linspace(-5, 5, 11)
    a, s = alpha_sigma(lam)
    np.testing.assert_allclose(a ** 2 + s ** 2, 1.0, atol=1e-6)
    np.testing.assert_allclose(np.log(a / s), lam, atol=1e-4)


def test_dpm_solver_2m_fed_the_exact_denoiser_converges_to_the_flow_endpoint_second_order():
    x_T = jnp.linspace(-2.5, 2.5, 11)
    errors = []
    for n in (20, 40, 80):
        lams = lambda_of(jnp.linspace(1.0, 0.0, n + 1))
        x = dpm_solver_2m(_exact_denoiser, x_T, lams)
        exact = _flow_endpoint(np.asarray(x_T), float(lams[0]), float(lams[-1]))
        errors.append(float(np.max(np.abs(np.asarray(x) - exact))))
    # error ~ steps^-2: each doubling divides it by about 4 (measured 3.7, 3.9)
    assert errors[0] / errors[1] > 3.0 and errors[1] / errors[2] > 3.0
    assert errors[-1] < 2e-3


def test_first_order_step_is_ddim():
    """With one step the solver is DDIM: x_t = a_t x0 + s_t (x_s - a_s x0) / s_s."""
    lams = jnp.asarray([-1.0, 0.5])
    x_s = jnp.asarray([0.7, -1.2])
    x = dpm_solver_2m(_exact_denoiser, x_s, lams)
    (a_s, s_s), (a_t, s_t) = alpha_sigma(lams[0]), alpha_sigma(lams[1])
    x0 = _exact_denoiser(x_s, lams[0])
    np.testing.assert_allclose(x, a_t * x0 + s_t * (x_s - a_s * x0) / s_s, rtol=1e-5)


def _maps():
    x = np.full((2, 8, 8, 8), 0.5, np.float32)
    x[:, :3] = 0.0
    x[0, 5, 5, 5] = 1.0
    x[1, 6, 2, 2] = 1.0
    return jnp.asarray(x)


@pytest.mark.slow
def test_estimate_keeps_the_known_region_and_is_a_probability():
    model = Denoiser(TINY, rngs=nnx.Rngs(0))
    x = _maps()
    keys = jax.random.split(jax.random.key(0), 2)
    est = np.asarray(sample_estimate(model, x, keys, n_samples=3, steps=3, guidance=2.0,
                                     chunk=1))
    xn = np.asarray(x)
    assert est.shape == xn.shape
    np.testing.assert_array_equal(est[xn == 0.0], 0.0)
    np.testing.assert_array_equal(est[xn == 1.0], 1.0)
    assert est.min() >= 0.0 and est.max() <= 1.0
    # the mean of 3 samples of 0/1-ish values is not constant over the unknown voxels
    assert np.std(est[xn == 0.5]) > 0


@pytest.mark.slow
def test_estimate_is_keyed_and_batch_independent():
    model = Denoiser(TINY, rngs=nnx.Rngs(0))
    x = _maps()
    keys = jax.random.split(jax.random.key(0), 2)
    kw = dict(n_samples=2, steps=2, guidance=1.5)
    both = np.asarray(sample_estimate(model, x, keys, chunk=2, **kw))
    one = np.asarray(sample_estimate(model, x[1:], keys[1:], chunk=1, **kw))
    np.testing.assert_allclose(both[1], one[0], atol=1e-5)
    other = np.asarray(sample_estimate(model, x, jax.random.split(jax.random.key(1), 2),
                                       chunk=2, **kw))
    assert not np.allclose(both, other)


@pytest.mark.slow
def test_diffusion_loss_is_finite_and_differentiable():
    model = Denoiser(TINY, rngs=nnx.Rngs(0))
    x = _maps()
    y = jnp.zeros_like(x).at[:, 5:7].set(1.0)
    loss, grads = nnx.value_and_grad(diffusion_loss)(model, x, y, jax.random.key(3))
    assert np.isfinite(float(loss))
    leaves = jax.tree.leaves(nnx.state(grads))
    assert any(float(jnp.abs(g).max()) > 0 for g in leaves)


def test_config_checks_channels():
    with pytest.raises(ConfigError, match="in_channels"):
        DiffusionConfig(unet=UNetConfig(in_channels=3, temb_dim=4))
