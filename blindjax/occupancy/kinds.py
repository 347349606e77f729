"""The learned predictor kinds, registered once: the checkpoints, `experiments.train` and the
benchmarks read this table, never a kind's name.

Each kind pairs its flax model and settings with what training needs: how its settings come
from the trainer's architecture knobs, its training loss, and whether its estimate is a
deterministic forward pass (the CNN's sigmoid) or drawn by sampling (the diffusion model).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import jax
from flax import nnx

from blindjax.occupancy.diffusion import Denoiser, DiffusionConfig, diffusion_loss
from blindjax.occupancy.unet import UNet, UNetConfig, bce_entropy_loss, cnn_features


@dataclasses.dataclass(frozen=True)
class LearnedKind:
    """name: the predictor option. model: the nnx module class, built as model(config, rngs).
    from_json: model.json's "config" -> the settings dataclass. train_config(widths, kernels,
    n_points, cond_dropout) -> settings. loss(model, partial_maps, targets, key,
    entropy_weight) -> scalar. sampled: the estimate is drawn (n samples), not computed once."""

    name: str
    model: type
    from_json: Callable[[dict], Any]
    train_config: Callable[..., Any]
    loss: Callable[..., jax.Array]
    sampled: bool

    def build(self, config, seed: int = 0):
        return self.model(config, rngs=nnx.Rngs(seed))


def _cnn_loss(model, x, y, key, entropy_weight):
    del key
    return bce_entropy_loss(model(cnn_features(x)), y, entropy_weight)


def _diffusion_loss(model, x, y, key, entropy_weight):
    del entropy_weight
    return diffusion_loss(model, x, y, key)


KINDS = {
    "cnn": LearnedKind(
        name="cnn", model=UNet, from_json=lambda d: UNetConfig(**d),
        train_config=lambda widths, kernels, n_points, cond_dropout: UNetConfig(
            in_channels=3, widths=widths, kernels=kernels, n_points=n_points),
        loss=_cnn_loss, sampled=False),
    "diffusion": LearnedKind(
        name="diffusion", model=Denoiser,
        from_json=lambda d: DiffusionConfig(unet=UNetConfig(**d["unet"]),
                                            cond_dropout=d["cond_dropout"]),
        train_config=lambda widths, kernels, n_points, cond_dropout: DiffusionConfig(
            unet=UNetConfig(in_channels=4, temb_dim=64, widths=widths, kernels=kernels,
                            n_points=n_points), cond_dropout=cond_dropout),
        loss=_diffusion_loss, sampled=True),
}


def get_kind(name: str) -> LearnedKind:
    if name not in KINDS:
        raise ValueError(f"unknown learned predictor {name!r}; learned kinds: "
                         f"{', '.join(sorted(KINDS))}")
    return KINDS[name]


__all__ = ["KINDS", "LearnedKind", "get_kind"]
