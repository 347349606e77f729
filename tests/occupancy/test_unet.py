"""The 3D U-Net: shapes, input checks, and the BCE + entropy loss against a closed form."""

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest
from flax import nnx

from blindjax.errors import ConfigError
from blindjax.occupancy.unet import UNet, UNetConfig, bce_entropy_loss, cnn_features

TINY = UNetConfig(widths=(4, 8, 8, 8), kernels=(5, 3, 3), n_points=2)


def test_unet_maps_a_grid_to_logits_of_the_same_grid():
    model = UNet(TINY, rngs=nnx.Rngs(0))
    x = cnn_features(jnp.full((2, 8, 16, 24), 0.5))
    assert x.shape == (2, 8, 16, 24, 3)
    assert nnx.jit(lambda m, x: m(x))(model, x).shape == (2, 8, 16, 24)


def test_unet_with_timestep_embedding():
    # TINY's layers (their initializers are already compiled) plus the embedding
    cfg = dataclasses.replace(TINY, in_channels=4, temb_dim=6)
    model = UNet(cfg, rngs=nnx.Rngs(0))
    y = model(jnp.zeros((1, 8, 16, 8, 4)), jnp.ones((1, 6)))
    assert y.shape == (1, 8, 16, 8)


def test_unet_rejects_grids_not_divisible_by_its_downsampling():
    model = UNet(TINY, rngs=nnx.Rngs(0))
    with pytest.raises(ValueError, match="divisible by 8"):
        model(jnp.zeros((1, 12, 16, 8, 3)))


def test_config_errors_name_the_field():
    with pytest.raises(ConfigError, match="kernels"):
        UNetConfig(widths=(4, 8), kernels=(3, 3))
    with pytest.raises(ConfigError, match="n_points"):
        UNetConfig(n_points=0)


def test_cnn_features_are_one_hot_free_unknown_contact():
    f = np.asarray(cnn_features(jnp.asarray([[[[0.0, 0.5, 1.0]]]])))
    np.testing.assert_array_equal(f[0, 0, 0], np.eye(3))


def test_bce_entropy_loss_matches_closed_form():
    rng = np.random.default_rng(0)
    logits = rng.normal(size=(3, 5)) * 3
    target = (rng.uniform(size=(3, 5)) > 0.6).astype(np.float64)
    p = 1 / (1 + np.exp(-logits))
    bce = -(target * np.log(p) + (1 - target) * np.log(1 - p)).mean()
    ent = -(p * np.log(p) + (1 - p) * np.log(1 - p)).mean()
    got = float(bce_entropy_loss(jnp.asarray(logits), jnp.asarray(target), 0.1))
    assert got == pytest.approx(bce - 0.1 * ent, rel=1e-5)


@pytest.mark.slow
def test_unet_trains_on_a_fixed_batch():
    """A few Adam steps lower the loss of one batch (the whole path differentiates)."""
    import optax

    model = UNet(TINY, rngs=nnx.Rngs(0))
    opt = nnx.Optimizer(model, optax.adam(3e-3), wrt=nnx.Param)
    x = jnp.full((2, 8, 8, 8), 0.5).at[:, :, :4].set(0.0)
    y = jnp.zeros((2, 8, 8, 8)).at[:, 2:5, 5:7, 2:6].set(1.0)

    @nnx.jit
    def step(model, opt):
        loss, g = nnx.value_and_grad(lambda m: bce_entropy_loss(m(cnn_features(x)), y, 0.01))(model)
        opt.update(model, g)
        return loss

    losses = [float(step(model, opt)) for _ in range(15)]
    assert losses[-1] < 0.7 * losses[0]
    assert all(np.isfinite(losses))
