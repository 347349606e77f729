"""The deformable sampling layer: its trilinear sampler against scipy, offsets and gradients."""

import jax
import jax.numpy as jnp
import numpy as np
from flax import nnx
from scipy.ndimage import map_coordinates

from blindjax.occupancy.deformable import DeformableSampling, trilinear


def test_trilinear_matches_scipy_map_coordinates_with_zero_outside():
    rng = np.random.default_rng(0)
    feat = rng.normal(size=(5, 6, 4, 3)).astype(np.float32)
    # points inside, on voxel centres, and up to 1.5 voxels outside the grid
    pts = rng.uniform(-1.5, 7.0, size=(200, 3)).astype(np.float32)
    pts[:10] = np.round(pts[:10])
    got = np.asarray(trilinear(jnp.asarray(feat), jnp.asarray(pts)))
    want = np.stack([map_coordinates(feat[..., c], pts.T.astype(np.float64), order=1,
                                     mode="grid-constant", cval=0.0) for c in range(3)], -1)
    np.testing.assert_allclose(got, want, atol=1e-5)


def test_layer_keeps_shape_and_starts_with_distinct_offsets():
    layer = DeformableSampling(8, n_points=4, rngs=nnx.Rngs(0))
    x = jax.random.normal(jax.random.key(1), (1, 4, 6, 4, 8))
    assert layer(x).shape == x.shape
    off = np.asarray(layer.offsets(x))
    assert off.shape == (1, 4, 6, 4, 4, 3)
    # the points start about a voxel apart, not all on the voxel itself
    spread = np.linalg.norm(off[..., 0, :] - off[..., 1, :], axis=-1)
    assert spread.min() > 1.0


def test_offset_head_gets_a_nonzero_gradient():
    layer = DeformableSampling(4, n_points=4, rngs=nnx.Rngs(0))
    x = jax.random.normal(jax.random.key(2), (1, 4, 6, 4, 4))

    def loss(layer):
        return jnp.sum(jnp.square(layer(x)))

    grads = nnx.grad(loss)(layer)
    g_kernel = np.abs(np.asarray(grads.offset_head.kernel[...])).max()
    g_bias = np.abs(np.asarray(grads.offset_head.bias[...])).max()
    assert g_kernel > 1e-4 and g_bias > 1e-4


def test_max_aggregation_picks_the_largest_sample():
    """With value/out projections set to identity, the layer adds max_p v(g + Δ_p)."""
    layer = DeformableSampling(1, n_points=2, rngs=nnx.Rngs(0))
    layer.value.kernel[...] = jnp.ones_like(layer.value.kernel[...])
    layer.value.bias[...] = jnp.zeros_like(layer.value.bias[...])
    layer.out.kernel[...] = jnp.ones_like(layer.out.kernel[...])
    layer.out.bias[...] = jnp.zeros_like(layer.out.bias[...])
    layer.offset_head.kernel[...] = jnp.zeros_like(layer.offset_head.kernel[...])
    layer.offset_head.bias[...] = jnp.asarray([1.0, 0, 0, -1.0, 0, 0])  # ±1 voxel along x
    x = jnp.arange(4.0).reshape(1, 4, 1, 1, 1)  # values 0 1 2 3 along x
    y = np.asarray(layer(x))[0, :, 0, 0, 0]
    # voxel i samples x[i+1] and x[i-1] (zero outside): max = i+1, except the last voxel: i-1
    np.testing.assert_allclose(y - np.arange(4.0), [1, 2, 3, 2])
