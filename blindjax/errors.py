"""Validation helpers used at API boundaries (jitted code cannot raise)."""

from __future__ import annotations

import numpy as np


def as_array(name: str, value, shape_tail: tuple[int, ...] | None = None) -> np.ndarray:
    """Concrete float array with a checked trailing shape and no NaN/inf."""
    arr = np.asarray(value, dtype=np.float64)
    if shape_tail is not None:
        n = len(shape_tail)
        if arr.ndim < n or tuple(arr.shape[arr.ndim - n:]) != tuple(shape_tail):
            raise ValueError(
                f"{name} must have shape (..., {', '.join(map(str, shape_tail))}), got {arr.shape}")
    bad = ~np.isfinite(arr)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"{name} has a non-finite value {arr[idx]} at index {idx}")
    return arr


def is_concrete(value) -> bool:
    """True when `value` holds concrete data (not a JAX tracer inside jit/vmap/grad)."""
    import jax

    return not isinstance(value, jax.core.Tracer)


def check_shape_tail(name: str, value, shape_tail: tuple[int, ...]) -> None:
    """Raise ValueError unless `value` (array or tracer) has shape (..., *shape_tail)."""
    shape = tuple(getattr(value, "shape", np.shape(value)))
    n = len(shape_tail)
    if len(shape) < n or shape[len(shape) - n:] != tuple(shape_tail):
        raise ValueError(
            f"{name} must have shape (..., {', '.join(map(str, shape_tail))}), got {shape}")


def check_finite(name: str, value) -> None:
    """Raise ValueError naming the first non-finite entry of `value` when it is concrete."""
    if is_concrete(value):
        as_array(name, value)


class ConfigError(ValueError):
    """A setting out of range: `field` (the dataclass field's name), `value`, what it `need`s.

    Raised by the library's frozen config dataclasses; the Hydra runner prefixes the config
    group, so a user reads e.g. `config key planner.eps=0.5: must be >= 1`.
    """

    def __init__(self, field: str, value, need: str):
        self.field, self.value, self.need = field, value, need
        super().__init__(f"{field}={value!r}: must be {need}")


def config_error(field: str, value, need: str) -> ConfigError:
    return ConfigError(field, value, need)


def is_int(v, low, high=None) -> bool:
    """v is an int (not a bool) in [low, high] (high None: no upper bound)."""
    return (isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v >= low
            and (high is None or v <= high))


def is_real(v, low, high=np.inf, open_low=False) -> bool:
    """v is a finite number (not a bool) in [low, high], or (low, high] with open_low."""
    ok = isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)
    return ok and np.isfinite(v) and (v > low if open_low else v >= low) and v <= high


def require(config, ok: bool, field: str, need: str) -> None:
    """Raise `config_error` for config.field unless ok (a settings dataclass's checks)."""
    if not ok:
        raise config_error(field, getattr(config, field), need)
