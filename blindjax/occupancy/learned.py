"""`predictor=cnn` and `predictor=diffusion`: the learned predictors behind the protocol.

Both load a checkpoint (`checkpoint.load_model`; default the one shipped for the domain), run
batched over scenes, and return estimates with the known voxels re-imposed (the loop
re-imposes them again).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from flax import nnx

from blindjax.errors import config_error
from blindjax.occupancy import checkpoint as ckpt
from blindjax.occupancy.diffusion import sample_estimate
from blindjax.occupancy.predictor import reimpose_known
from blindjax.occupancy.unet import cnn_features
from blindjax.world.scenes import get_domain


@dataclasses.dataclass(frozen=True)
class CNNConfig:
    """checkpoint: directory of a checkpoint (`blindjax.occupancy.checkpoint`); None = the one
    shipped for the domain, results/checkpoints/cnn/<domain>."""

    checkpoint: str | None = None


@dataclasses.dataclass(frozen=True)
class DiffusionPredictorConfig:
    """checkpoint: as CNNConfig's (default results/checkpoints/diffusion/<domain>).
    n_samples: samples averaged per estimate (paper: 50). steps: DPM-Solver++(2M) steps
    (10–20 are enough guided, FACTS.md). guidance: classifier-free guidance weight w (> 1).
    chunk: scenes sampled together (2 × n_samples × chunk grids per guided network call;
    the largest divisor of the batch up to it is used). Estimates do not depend on it.
    None: 4 on an accelerator, 1 on the CPU (at the shipped widths 4 × 100 grids a call
    exceed a 24 GB machine and XLA aborts the process)."""

    checkpoint: str | None = None
    n_samples: int = 50
    steps: int = 10
    guidance: float = 2.0
    chunk: int | None = None

    def __post_init__(self):
        if self.n_samples < 1:
            raise config_error("n_samples", self.n_samples, ">= 1")
        if self.steps < 1:
            raise config_error("steps", self.steps, ">= 1")
        if not self.guidance >= 1:
            raise config_error("guidance", self.guidance, ">= 1 (the paper uses w > 1)")
        if self.chunk is not None and self.chunk < 1:
            raise config_error("chunk", self.chunk, ">= 1")


def _load(kind: str, domain: str, path):
    shape = tuple(get_domain(domain).cabinet.unknown_shape)
    path = ckpt.shipped_path(kind, domain) if path is None else path
    model, meta = ckpt.load_model(path, kind, domain, shape)
    return model, meta, shape


def _check_input(name: str, partial_maps, shape) -> None:
    got = tuple(partial_maps.shape[1:])
    if partial_maps.ndim != 4 or got != shape:
        raise ValueError(f"predictor {name!r} takes partial maps (B, {', '.join(map(str, shape))})"
                         f", got {tuple(partial_maps.shape)}")


def _known(partial_maps, estimate):
    return reimpose_known(estimate, partial_maps == 0.0, partial_maps == 1.0)


class CNNPredictor:
    """The 3D U-Net: one forward pass, sigmoid, known voxels re-imposed."""

    name = "cnn"
    informative = True

    def __init__(self, domain: str, config: CNNConfig = CNNConfig()):
        self.config = config
        self.model, self.meta, self.shape = _load("cnn", domain, config.checkpoint)
        graphdef, state = nnx.split(self.model)

        @jax.jit
        def predict(state, x):
            model = nnx.merge(graphdef, state)
            return _known(x, jax.nn.sigmoid(model(cnn_features(x))))

        self._state, self._predict = state, predict

    def __call__(self, partial_maps, keys):
        del keys  # deterministic
        _check_input(self.name, partial_maps, self.shape)
        return self._predict(self._state, jnp.asarray(partial_maps, jnp.float32))


class DiffusionPredictor:
    """The guided, known-region-reinforced DPM-Solver++(2M) sampler; the mean of n_samples."""

    name = "diffusion"
    informative = True

    def __init__(self, domain: str, config: DiffusionPredictorConfig = DiffusionPredictorConfig()):
        self.config = config
        self.model, self.meta, self.shape = _load("diffusion", domain, config.checkpoint)
        graphdef, state = nnx.split(self.model)
        c = config

        @jax.jit
        def predict(state, x, keys):
            model = nnx.merge(graphdef, state)
            return sample_estimate(model, x, keys, n_samples=c.n_samples, steps=c.steps,
                                   guidance=c.guidance, chunk=chunk_of(x.shape[0]))

        self.chunk = c.chunk if c.chunk is not None else (
            1 if jax.default_backend() == "cpu" else 4)

        def chunk_of(b: int) -> int:
            return max(d for d in range(1, min(self.chunk, b) + 1) if b % d == 0)

        self._state, self._predict = state, predict

    def __call__(self, partial_maps, keys):
        _check_input(self.name, partial_maps, self.shape)
        return self._predict(self._state, jnp.asarray(partial_maps, jnp.float32), keys)
