"""The paper's 3D U-Net (flax nnx) and the CNN predictor's loss.

    x (B, X, Y, Z, C_in) ─ stem conv 3³ ─────────────────────────── skip 0 ─┐
      encoder stage s: conv k_s³ stride 2 → conv 3³ (+ timestep bias) → deformable sampling
      (large kernels, each stage halves every axis: 24×40×32 → 12×20×16 → 6×10×8 → 3×5×4)
      decoder stage s: transposed conv stride 2 → concat skip → conv 3³ → conv 3³
    → conv 1³ → logits (B, X, Y, Z); occupancy = sigmoid(logits)

Every axis of the input must be divisible by 2^stages. `temb_dim` > 0 adds a per-stage bias
from a timestep embedding (the diffusion model's backbone); the CNN uses 0.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import optax
from flax import nnx

from blindjax.errors import config_error
from blindjax.occupancy.deformable import DeformableSampling

HEAD_BIAS = -4.0


@dataclasses.dataclass(frozen=True)
class UNetConfig:
    """in_channels: input features per voxel. widths: channels of the stem and of each encoder
    stage (len = stages + 1). kernels: each encoder stage's downsampling kernel size
    (len = stages). n_points: deformable sampling points. temb_dim: timestep embedding
    width (0 = none)."""

    in_channels: int = 3
    widths: tuple[int, ...] = (16, 32, 48, 64)
    kernels: tuple[int, ...] = (7, 5, 3)
    n_points: int = 4
    temb_dim: int = 0

    def __post_init__(self):
        object.__setattr__(self, "widths", tuple(int(w) for w in self.widths))
        object.__setattr__(self, "kernels", tuple(int(k) for k in self.kernels))
        if self.in_channels < 1:
            raise config_error("in_channels", self.in_channels, ">= 1")
        if len(self.widths) < 2 or min(self.widths) < 1:
            raise config_error("widths", self.widths, "at least 2 positive widths")
        if len(self.kernels) != len(self.widths) - 1 or min(self.kernels) < 1:
            raise config_error("kernels", self.kernels,
                               f"{len(self.widths) - 1} positive sizes (one per stage)")
        if not 1 <= self.n_points <= 14:
            raise config_error("n_points", self.n_points, "in 1..14")
        if self.temb_dim < 0:
            raise config_error("temb_dim", self.temb_dim, ">= 0")

    @property
    def stages(self) -> int:
        return len(self.kernels)


def _norm(ch: int, rngs) -> nnx.GroupNorm:
    return nnx.GroupNorm(ch, num_groups=min(8, ch), rngs=rngs)


class ConvBlock(nnx.Module):
    """conv (kernel k, stride s) → GroupNorm → GELU."""

    def __init__(self, c_in: int, c_out: int, k: int = 3, stride: int = 1, *, rngs):
        self.conv = nnx.Conv(c_in, c_out, kernel_size=(k,) * 3, strides=(stride,) * 3,
                             padding="SAME", rngs=rngs)
        self.norm = _norm(c_out, rngs)

    def __call__(self, x):
        return jax.nn.gelu(self.norm(self.conv(x)))


class Encoder(nnx.Module):
    def __init__(self, c_in, c_out, k, n_points, temb_dim, *, rngs):
        self.down = ConvBlock(c_in, c_out, k, 2, rngs=rngs)
        self.conv = ConvBlock(c_out, c_out, 3, rngs=rngs)
        self.temb = nnx.Linear(temb_dim, c_out, rngs=rngs) if temb_dim else None
        self.deform = DeformableSampling(c_out, n_points, rngs=rngs)

    def __call__(self, x, temb):
        h = self.down(x)
        if self.temb is not None:
            h = h + self.temb(temb)[:, None, None, None, :]
        return self.deform(self.conv(h))


class Decoder(nnx.Module):
    def __init__(self, c_in, c_skip, c_out, temb_dim, *, rngs):
        self.up = nnx.ConvTranspose(c_in, c_out, kernel_size=(2, 2, 2), strides=(2, 2, 2),
                                    padding="SAME", rngs=rngs)
        self.conv1 = ConvBlock(c_out + c_skip, c_out, 3, rngs=rngs)
        self.conv2 = ConvBlock(c_out, c_out, 3, rngs=rngs)
        self.temb = nnx.Linear(temb_dim, c_out, rngs=rngs) if temb_dim else None

    def __call__(self, x, skip, temb):
        h = self.conv1(jnp.concatenate([self.up(x), skip], axis=-1))
        if self.temb is not None:
            h = h + self.temb(temb)[:, None, None, None, :]
        return self.conv2(h)


class UNet(nnx.Module):
    """x (B, X, Y, Z, in_channels), temb (B, temb_dim) or None -> logits (B, X, Y, Z)."""

    def __init__(self, config: UNetConfig, *, rngs: nnx.Rngs):
        self.config = config
        w, t = config.widths, config.temb_dim
        self.stem = ConvBlock(config.in_channels, w[0], 3, rngs=rngs)
        self.encoders = nnx.List([Encoder(w[s], w[s + 1], config.kernels[s], config.n_points, t,
                                          rngs=rngs) for s in range(config.stages)])
        self.decoders = nnx.List([Decoder(w[s + 1], w[s], w[s], t, rngs=rngs)
                                  for s in reversed(range(config.stages))])
        # Targets are sparse (1-5 % of the voxels occupied): starting at p = sigmoid(-4) = 2 %
        # skips the first epochs' walk of the bias from p = 0.5 down to the prior.
        self.head = nnx.Conv(w[0], 1, kernel_size=(1, 1, 1), rngs=rngs,
                             bias_init=nnx.initializers.constant(HEAD_BIAS))

    def __call__(self, x: jax.Array, temb: jax.Array | None = None) -> jax.Array:
        m = 1 << self.config.stages
        if any(n % m for n in x.shape[1:4]):
            raise ValueError(f"UNet input {x.shape}: every grid axis must be divisible by {m}")
        h = self.stem(x)
        skips = [h]
        for enc in self.encoders:
            h = enc(h, temb)
            skips.append(h)
        skips.pop()
        for dec in self.decoders:
            h = dec(h, skips.pop(), temb)
        return self.head(h)[..., 0]


def cnn_features(partial_maps: jax.Array) -> jax.Array:
    """(B, X, Y, Z) partial maps in {0, 0.5, 1} -> (B, X, Y, Z, 3) one-hot (free, unknown,
    contact)."""
    x = partial_maps
    return jnp.stack([x == 0.0, (x > 0.0) & (x < 1.0), x == 1.0], axis=-1).astype(jnp.float32)


def bce_entropy_loss(logits: jax.Array, target: jax.Array, entropy_weight: float) -> jax.Array:
    """Mean binary cross-entropy minus `entropy_weight` × the mean per-voxel binary entropy of
    the prediction (the paper's regularizer against over-confidence)."""
    bce = optax.sigmoid_binary_cross_entropy(logits, target)
    p_log_p = jax.nn.sigmoid(logits) * jax.nn.log_sigmoid(logits)
    q_log_q = jax.nn.sigmoid(-logits) * jax.nn.log_sigmoid(-logits)
    entropy = -(p_log_p + q_log_q)
    return jnp.mean(bce) - entropy_weight * jnp.mean(entropy)
