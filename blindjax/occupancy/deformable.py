"""The paper's deformable sampling layer: learned offsets, trilinear sampling, a max over points.

For every voxel g a small conv head predicts n_points offsets Δg_p (in voxels); the value
features v are sampled by trilinear interpolation at g + Δg_p (zero outside the grid) and
aggregated by y(g) = max_p v(g + Δg_p) (the paper replaces deformable attention's softmax-weighted
sum with a max, which is stable under sparse contact inputs). The layer is residual:
out = x + W_o y.

Initialisation: a zero offset head starts every point on the voxel itself, where the max over
identical samples passes gradient to one point only and the offsets' gradients are near zero
(FACTS.md). The head's bias therefore starts at fixed offsets spread over a cube of
±`init_spread` voxels (distinct points, so the max selects among different features), and its
kernel at small random values.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from flax import nnx


def trilinear(features: jax.Array, points: jax.Array) -> jax.Array:
    """features (X, Y, Z, C), points (..., 3) in voxel-index coordinates -> (..., C).

    Linear interpolation between the 8 surrounding voxels; voxels outside the grid count as
    zero (scipy.ndimage.map_coordinates(order=1, mode="grid-constant", cval=0) per channel).
    """
    shape = jnp.asarray(features.shape[:3])
    base = jnp.floor(points)
    frac = points - base
    base = base.astype(jnp.int32)
    out = jnp.zeros(points.shape[:-1] + features.shape[3:], features.dtype)
    for corner in range(8):
        bits = jnp.asarray([(corner >> 2) & 1, (corner >> 1) & 1, corner & 1])
        idx = base + bits
        w = jnp.prod(jnp.where(bits == 1, frac, 1.0 - frac), axis=-1)
        inside = jnp.all((idx >= 0) & (idx < shape), axis=-1)
        safe = jnp.clip(idx, 0, shape - 1)
        val = features[safe[..., 0], safe[..., 1], safe[..., 2]]
        out = out + (w * inside).astype(features.dtype)[..., None] * val
    return out


def _spread(n_points: int, spread: float) -> np.ndarray:
    """(n_points * 3,) initial offsets: corners of a cube of half-size `spread` (then points
    on its axes), distinct for up to 14 points."""
    corners = [np.array([sx, sy, sz]) for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
    axes = [s * np.eye(3)[a] for a in range(3) for s in (-1, 1)]
    pts = (corners + axes)[:n_points]
    if n_points > len(pts):
        raise ValueError(f"n_points={n_points}: at most {len(corners) + len(axes)} supported")
    return (spread * np.stack(pts)).reshape(-1).astype(np.float32)


class DeformableSampling(nnx.Module):
    """x (B, X, Y, Z, C) -> (B, X, Y, Z, C): residual max over n_points deformed samples."""

    def __init__(self, channels: int, n_points: int = 4, init_spread: float = 1.0, *,
                 rngs: nnx.Rngs):
        self.n_points = n_points
        self.offset_head = nnx.Conv(
            channels, 3 * n_points, kernel_size=(3, 3, 3), padding="SAME",
            kernel_init=nnx.initializers.normal(0.01),
            bias_init=lambda *_: jnp.asarray(_spread(n_points, init_spread)), rngs=rngs)
        self.value = nnx.Conv(channels, channels, kernel_size=(1, 1, 1), rngs=rngs)
        self.out = nnx.Conv(channels, channels, kernel_size=(1, 1, 1), rngs=rngs)

    def offsets(self, x: jax.Array) -> jax.Array:
        """(B, X, Y, Z, n_points, 3) offsets in voxels."""
        off = self.offset_head(x)
        return off.reshape(off.shape[:-1] + (self.n_points, 3))

    def __call__(self, x: jax.Array) -> jax.Array:
        b, nx, ny, nz, _ = x.shape
        grid = jnp.stack(jnp.meshgrid(jnp.arange(nx), jnp.arange(ny), jnp.arange(nz),
                                      indexing="ij"), axis=-1).astype(x.dtype)
        points = grid[None, :, :, :, None, :] + self.offsets(x)
        v = self.value(x)
        sampled = jax.vmap(trilinear)(v, points)  # (B, X, Y, Z, P, C)
        return x + self.out(jnp.max(sampled, axis=-2))
