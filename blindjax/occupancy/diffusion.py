"""The diffusion predictor: the U-Net backbone as a conditional denoiser, DPM-Solver++(2M),
RePaint's known-region re-imposition and classifier-free guidance (paper, "Diffusion
Predictor"; FACTS.md "Diffusion sampling").

Data: x0 = 2·occupancy − 1 ∈ {−1, 1} over the unknown region. VP schedule, linear in the
log-SNR: λ(t) = λ_max + t (λ_min − λ_max), α² = sigmoid(2λ), σ² = sigmoid(−2λ) (λ ∈ [−5, 5]:
α_T = 0.0067, σ at the end 0.0067). The network predicts x0's occupancy logits, so the data
prediction x̂0 = tanh(logits / 2) lies in (−1, 1) (the "thresholding" bounded data wants) and
training is a binary cross-entropy at a uniformly drawn t.

Condition c = (x_obs, m): the observed voxels' values (free / contact one-hot) and the mask
m (1 observed). Training drops x_obs (not m, as the paper writes ε(x_t, t, ∅, m)) with
probability `cond_dropout`; sampling guides with x̂0 = x̂0_u + w (x̂0_c − x̂0_u) (the paper's
ε-form, which is the same combination since ε is affine in x̂0 at fixed x_t), clipped to
[−1, 1]. After every solver step the known region is re-imposed,
x_t ← m ⊙ (α_t x_obs + σ_t ε) + (1 − m) ⊙ x_t with fresh ε. The estimate is the voxelwise mean
of n_samples samples drawn as one batch, the known voxels exact.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import optax
from flax import nnx

from blindjax.errors import config_error
from blindjax.occupancy.unet import UNet, UNetConfig

LAMBDA_MIN, LAMBDA_MAX = -5.0, 5.0


def lambda_of(t):
    """log-SNR at time t ∈ [0, 1] (t = 1 is noise)."""
    return LAMBDA_MAX + t * (LAMBDA_MIN - LAMBDA_MAX)


def alpha_sigma(lam):
    """(α, σ) of log-SNR λ on the VP path (α² + σ² = 1, λ = log(α/σ))."""
    return jnp.sqrt(jax.nn.sigmoid(2.0 * lam)), jnp.sqrt(jax.nn.sigmoid(-2.0 * lam))


def dpm_solver_2m(denoise, x_T, lambdas, *, reimpose=None, lower_order_final: bool = True):
    """DPM-Solver++(2M), data prediction, from lambdas[0] (noise) to lambdas[-1].

    denoise(x, lam) -> x̂0 (same shape as x). lambdas: (n + 1,) increasing log-SNRs.
    reimpose(x, lam, i) -> x, applied after step i (RePaint), or None. The first step is
    first order (no history); with lower_order_final and n < 15 the last is too.
    Returns x at lambdas[-1].
    """
    n = lambdas.shape[0] - 1
    alpha, sigma = alpha_sigma(lambdas)

    def step(carry, i):
        x, x0_prev = carry
        lam_s, lam_t = lambdas[i], lambdas[i + 1]
        x0 = denoise(x, lam_s)
        h = lam_t - lam_s
        r0 = (lam_s - lambdas[jnp.maximum(i - 1, 0)]) / h
        first = i == 0
        if lower_order_final and n < 15:
            first = first | (i == n - 1)
        d = jnp.where(first, x0, x0 + 0.5 * (x0 - x0_prev) / jnp.where(first, 1.0, r0))
        x_new = (sigma[i + 1] / sigma[i]) * x - alpha[i + 1] * jnp.expm1(-h) * d
        if reimpose is not None:
            x_new = reimpose(x_new, lam_t, i)
        return (x_new, x0), None

    (x, _), _ = jax.lax.scan(step, (x_T, jnp.zeros_like(x_T)), jnp.arange(n))
    return x


@dataclasses.dataclass(frozen=True)
class DiffusionConfig:
    """The denoiser's backbone (`unet`, 4 input channels: x_t, observed free, observed
    contact, mask) and its timestep embedding; cond_dropout: training's condition-dropout
    probability (classifier-free guidance)."""

    unet: UNetConfig = UNetConfig(in_channels=4, temb_dim=64)
    cond_dropout: float = 0.15

    def __post_init__(self):
        if self.unet.in_channels != 4:
            raise config_error("unet.in_channels", self.unet.in_channels,
                               "4 (x_t, observed free, observed contact, mask)")
        if self.unet.temb_dim < 2 or self.unet.temb_dim % 2:
            raise config_error("unet.temb_dim", self.unet.temb_dim, "an even number >= 2")
        if not 0 <= self.cond_dropout < 1:
            raise config_error("cond_dropout", self.cond_dropout, "in [0, 1)")


def sinusoidal(lam, dim: int):
    """(B,) log-SNRs -> (B, dim) sinusoidal features."""
    freqs = jnp.exp(jnp.linspace(0.0, jnp.log(100.0), dim // 2))
    arg = (lam / LAMBDA_MAX)[:, None] * freqs[None, :]
    return jnp.concatenate([jnp.sin(arg), jnp.cos(arg)], axis=-1)


class Denoiser(nnx.Module):
    """(x_t (B,X,Y,Z), condition (B,X,Y,Z,3), lam (B,)) -> x0 occupancy logits (B,X,Y,Z)."""

    def __init__(self, config: DiffusionConfig, *, rngs: nnx.Rngs):
        self.config = config
        d = config.unet.temb_dim
        self.temb1 = nnx.Linear(d, d, rngs=rngs)
        self.temb2 = nnx.Linear(d, d, rngs=rngs)
        self.unet = UNet(config.unet, rngs=rngs)

    def __call__(self, x_t, condition, lam):
        d = self.config.unet.temb_dim
        temb = self.temb2(jax.nn.gelu(self.temb1(sinusoidal(lam, d))))
        return self.unet(jnp.concatenate([x_t[..., None], condition], axis=-1), temb)


def condition_of(partial_maps, keep_obs=None):
    """(B, X, Y, Z) partial maps -> (B, X, Y, Z, 3) (observed free, observed contact, mask);
    keep_obs (B,) bool False drops the observed values (the mask stays)."""
    free, con = partial_maps == 0.0, partial_maps == 1.0
    mask = free | con
    if keep_obs is not None:
        k = keep_obs[:, None, None, None]
        free, con = free & k, con & k
    return jnp.stack([free, con, mask], axis=-1).astype(jnp.float32)


def known_x0(partial_maps):
    """(x_obs ∈ {−1, 1}, m) of partial maps: −1 free, +1 contact; m = observed."""
    free, con = partial_maps == 0.0, partial_maps == 1.0
    return jnp.where(con, 1.0, -1.0), (free | con).astype(jnp.float32)


def diffusion_loss(model: Denoiser, partial_maps, targets, key):
    """BCE of the x0 prediction at t ~ U(0, 1), x0 = the target with the known voxels imposed
    (what the sampler's re-imposition makes of it), condition dropped with cond_dropout."""
    kt, kn, kd = jax.random.split(key, 3)
    b = partial_maps.shape[0]
    x_obs, m = known_x0(partial_maps)
    x0 = m * x_obs + (1.0 - m) * (2.0 * targets - 1.0)
    lam = lambda_of(jax.random.uniform(kt, (b,)))
    a, s = alpha_sigma(lam)
    x_t = a[:, None, None, None] * x0 + s[:, None, None, None] * jax.random.normal(kn, x0.shape)
    keep = jax.random.uniform(kd, (b,)) >= model.config.cond_dropout
    logits = model(x_t, condition_of(partial_maps, keep), lam)
    return jnp.mean(optax.sigmoid_binary_cross_entropy(logits, 0.5 * (x0 + 1.0)))


def sample_estimate(model: Denoiser, partial_maps, keys, *, n_samples: int, steps: int,
                    guidance: float, chunk: int = 1):
    """Occupancy estimates (B, X, Y, Z) in [0, 1]: the voxelwise mean of n_samples samples
    per scene, known voxels exact. keys: (B,) PRNG keys. `chunk` scenes (n_samples × chunk
    grids, twice that in the guided network call) are sampled at a time."""
    b = partial_maps.shape[0]
    if b % chunk:
        raise ValueError(f"batch {b} is not a multiple of chunk {chunk}")
    lambdas = lambda_of(jnp.linspace(1.0, 0.0, steps + 1))

    def scenes(args):
        maps, ks = args  # (chunk, X, Y, Z), (chunk,)
        grid = maps.shape[1:]
        rep = jnp.repeat(maps, n_samples, axis=0)  # (chunk * N, X, Y, Z)
        x_obs, m = known_x0(rep)
        cond = condition_of(rep)
        uncond = condition_of(rep, jnp.zeros(rep.shape[0], bool))
        both = jnp.concatenate([cond, uncond])
        k0 = jax.vmap(lambda k: jax.random.fold_in(k, 0))(ks)
        noise = jax.vmap(lambda k: jax.random.normal(k, (n_samples,) + grid))(k0)
        x_T = noise.reshape(rep.shape)

        def denoise(x, lam):
            lam_b = jnp.full((2 * x.shape[0],), lam)
            logits = model(jnp.concatenate([x, x]), both, lam_b)
            x0_c, x0_u = jnp.split(jnp.tanh(0.5 * logits), 2)
            return jnp.clip(x0_u + guidance * (x0_c - x0_u), -1.0, 1.0)

        def reimpose(x, lam, i):
            ki = jax.vmap(lambda k: jax.random.fold_in(k, i + 1))(ks)
            eps = jax.vmap(lambda k: jax.random.normal(k, (n_samples,) + grid))(ki)
            a, s = alpha_sigma(lam)
            return m * (a * x_obs + s * eps.reshape(x.shape)) + (1.0 - m) * x

        x = dpm_solver_2m(denoise, x_T, lambdas, reimpose=reimpose)
        occ = 0.5 * (jnp.clip(x, -1.0, 1.0) + 1.0)
        est = occ.reshape((maps.shape[0], n_samples) + grid).mean(axis=1)
        return jnp.where(maps == 0.0, 0.0, jnp.where(maps == 1.0, 1.0, est))

    split = (partial_maps.reshape((b // chunk, chunk) + partial_maps.shape[1:]),
             keys.reshape((b // chunk, chunk) + keys.shape[1:]))
    out = jax.lax.map(scenes, split)
    return out.reshape(partial_maps.shape)
