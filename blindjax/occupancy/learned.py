"""`predictor=cnn` and `predictor=diffusion`: the learned predictors behind the protocol.

Both load a checkpoint (`checkpoint.load_model`; default the one shipped for the domain), run
batched over scenes, and return estimates with the known voxels re-imposed (the loop
re-imposes them again).
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
from flax import nnx

from blindjax.errors import config_error
from blindjax.occupancy import checkpoint as ckpt
from blindjax.occupancy.diffusion import sample_estimate
from blindjax.occupancy.predictor import reimpose_known
from blindjax.occupancy.unet import cnn_features
from blindjax.world.scenes import get_domain

# XLA's GPU autotuner, kept on for the networks where the entry points turn it off for the
# planner (experiments.runner.compiling): on a cold H100 (2026-12-24, results/bench/autotune/)
# level 0 made the CNN 14x and the diffusion estimate 17x slower (B = 200 CNN call 36 -> 525
# ms) for 25 s less compiling.
NETWORK_AUTOTUNE_LEVEL = 4


def check_autotune_level(level) -> None:
    if level is not None and (isinstance(level, bool) or not isinstance(level, int)
                              or not 0 <= level <= 4):
        raise config_error("autotune_level", level,
                           "an XLA GPU autotune level 0..4, or None (XLA_FLAGS decides)")


@dataclasses.dataclass(frozen=True)
class CNNConfig:
    """checkpoint: directory of a checkpoint (`blindjax.occupancy.checkpoint`); None = the one
    shipped for the domain, results/checkpoints/cnn/<domain>. autotune_level: XLA's GPU
    autotune level for the network's compile (default 4, XLA's own, whatever XLA_FLAGS says for
    the rest; None: XLA_FLAGS decides). A CPU ignores it."""

    checkpoint: str | None = None
    autotune_level: int | None = NETWORK_AUTOTUNE_LEVEL

    def __post_init__(self):
        check_autotune_level(self.autotune_level)


@dataclasses.dataclass(frozen=True)
class DiffusionPredictorConfig:
    """checkpoint: as CNNConfig's (default results/checkpoints/diffusion/<domain>).
    n_samples: samples averaged per estimate (paper: 50). steps: DPM-Solver++(2M) steps
    (10–20 are enough guided, FACTS.md). guidance: classifier-free guidance weight w (> 1).
    chunk: scenes sampled together (2 × n_samples × chunk grids per guided network call;
    the largest divisor of the batch up to it is used). Estimates do not depend on it.
    None: 4 on an accelerator, 1 on the CPU (at the shipped widths 4 × 100 grids a call
    exceed a 24 GB machine and XLA aborts the process). autotune_level: as CNNConfig's."""

    checkpoint: str | None = None
    n_samples: int = 50
    steps: int = 10
    guidance: float = 2.0
    chunk: int | None = None
    autotune_level: int | None = NETWORK_AUTOTUNE_LEVEL

    def __post_init__(self):
        check_autotune_level(self.autotune_level)
        if self.n_samples < 1:
            raise config_error("n_samples", self.n_samples, ">= 1")
        if self.steps < 1:
            raise config_error("steps", self.steps, ">= 1")
        if not self.guidance >= 1:
            raise config_error("guidance", self.guidance, ">= 1 (the paper uses w > 1)")
        if self.chunk is not None and self.chunk < 1:
            raise config_error("chunk", self.chunk, ">= 1")


class LearnedPredictor:
    """A checkpointed network behind the protocol. `name` is also its checkpoint's kind; the
    checkpoint is config.checkpoint (None: the one shipped for the domain), split once into
    graph and state, with `forward` jitted over the state. A subclass says its forward pass,
    `forward(model, x)` on (B, X', Y', Z') float32 partial maps, and `keyed`: whether it
    also takes the call's keys, `forward(model, x, keys)`."""

    informative = True
    keyed = False

    def __init__(self, domain: str, config):
        self.config = config
        self.shape = tuple(get_domain(domain).cabinet.unknown_shape)
        path = ckpt.checkpoint_path(self.name, domain, config.checkpoint)
        self.model, self.meta = ckpt.load_model(path, self.name, domain, self.shape)
        graphdef, self._state = nnx.split(self.model)
        level = config.autotune_level
        options = None if level is None else {"xla_gpu_autotune_level": level}  # a CPU ignores it

        @functools.partial(jax.jit, compiler_options=options)
        def predict(state, *inputs):
            return self.forward(nnx.merge(graphdef, state), *inputs)

        self._predict = predict

    def __call__(self, partial_maps, keys):
        got = tuple(partial_maps.shape[1:])
        if partial_maps.ndim != 4 or got != self.shape:
            raise ValueError(f"predictor {self.name!r} takes partial maps "
                             f"(B, {', '.join(map(str, self.shape))}), "
                             f"got {tuple(partial_maps.shape)}")
        x = jnp.asarray(partial_maps, jnp.float32)
        return self._predict(self._state, x, keys) if self.keyed else self._predict(self._state, x)


class CNNPredictor(LearnedPredictor):
    """The 3D U-Net: one forward pass, sigmoid, known voxels re-imposed."""

    name = "cnn"

    def __init__(self, domain: str, config: CNNConfig = CNNConfig()):
        super().__init__(domain, config)

    def forward(self, model, x):
        estimate = jax.nn.sigmoid(model(cnn_features(x)))
        return reimpose_known(estimate, x == 0.0, x == 1.0)


class DiffusionPredictor(LearnedPredictor):
    """The guided, known-region-reinforced DPM-Solver++(2M) sampler; the mean of n_samples."""

    name = "diffusion"
    keyed = True
    running_only = True  # compute-bound: ~0.135 s a scene an iteration on an H100 at any batch

    def __init__(self, domain: str, config: DiffusionPredictorConfig = DiffusionPredictorConfig()):
        super().__init__(domain, config)
        self.chunk = config.chunk if config.chunk is not None else (
            1 if jax.default_backend() == "cpu" else 4)

    def _chunk_of(self, b: int) -> int:
        """The largest divisor of the batch b up to `chunk`: the scenes sampled together."""
        return max(d for d in range(1, min(self.chunk, b) + 1) if b % d == 0)

    def forward(self, model, x, keys):
        c = self.config
        return sample_estimate(model, x, keys, n_samples=c.n_samples, steps=c.steps,
                               guidance=c.guidance, chunk=self._chunk_of(x.shape[0]))
