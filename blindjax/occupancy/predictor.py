"""The known-region guarantee, the predictions' check, and `predictor=none` (the protocol is
`blindjax.contracts.Predictor`).

A predictor maps partial maps of the unknown region, in {0 free, 0.5 unknown, 1 contact}, to
occupancy estimates in [0, 1]. Whatever it returns, the loop then re-imposes what the robot
knows (`reimpose_known`): voxels it swept free are 0 and voxels marked at contacts are 1, so a
prediction can add structure but never overrule an observation.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np


@dataclasses.dataclass(frozen=True)
class NoPredictorConfig:
    """`predictor=none` has no settings."""


class NoPredictor:
    """`predictor=none`: the partial map itself is the occupancy estimate."""

    name = "none"
    informative = False

    def __init__(self, domain: str | None = None, config: NoPredictorConfig = NoPredictorConfig()):
        del domain, config

    def __call__(self, partial_maps, keys):
        del keys
        return partial_maps


def reimpose_known(estimate, free, contact):
    """The estimate with the known region restored: free voxels 0, contact voxels 1 (free
    wins, as in `blindjax.loop.partial_map`). All arrays share their shape."""
    return jnp.where(free, 0.0, jnp.where(contact, 1.0, estimate)).astype(jnp.float32)


@jax.jit
def _summary(x):
    finite = jnp.isfinite(x)
    return (jnp.all(finite), jnp.min(jnp.where(finite, x, jnp.inf)),
            jnp.max(jnp.where(finite, x, -jnp.inf)))


def check_prediction(name: str, estimate, expected_shape: tuple[int, ...]) -> None:
    """Raise ValueError unless `estimate` has `expected_shape` and finite values in [0, 1]."""
    shape = tuple(np.shape(estimate))
    if shape != tuple(expected_shape):
        raise ValueError(f"predictor {name!r} returned shape {shape}, expected "
                         f"{tuple(expected_shape)} (batch, then the unknown region)")
    finite, lo, hi = (np.asarray(v) for v in _summary(estimate))
    if not finite or lo < 0.0 or hi > 1.0:
        arr = np.asarray(estimate)
        bad = ~np.isfinite(arr) | (arr < 0.0) | (arr > 1.0)
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"predictor {name!r} returned {int(bad.sum())} value(s) that are not "
                         f"occupancy probabilities in [0, 1], first {arr[idx]} at index {idx}")
