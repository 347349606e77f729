"""What the residual localizers share (`contact.cpf`, `contact.posterior`): the unexplored
probe's default, the learned link estimator as a per-link prior, and the check of the
joint-signal window they read."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from blindjax import errors
from blindjax.contact import link_estimator

N_LINKS = 7  # link 0 (the static base) .. 6
# 1.5 voxels (world.VOXEL_SIZE) outward. Measured on the loop's first contacts (CHS plans on
# the geometric backend, 12 scenes a domain, paper preset, 2026-12-23): the true sample's own
# voxel was known free in 12 of 12 contacts of each domain, still in 12/12 at 1 cm outward, in
# 2/12 pipes and 3/12 shelf at 2 cm, in 0/12 and 1/12 at 3 cm; the probe still finds ~3/4 of
# all samples' probes known free at 2 cm (89-91 % at 0), so the refinement keeps its bite.
UNEXPLORED_PROBE_M = 0.03


def check_settings(config, max_rays: int) -> None:
    """Raise a ConfigError for the first bad setting the localizers share: the friction cone
    (mu, n_rays), the residual model (residual_std, which becomes a tuple of floats,
    residual_samples) and the refinements (admissible, unexplored, unexplored_probe_m,
    link_estimator, link_estimator_checkpoint, link_estimator_floor)."""
    need = functools.partial(errors.require, config)
    need(errors.is_real(config.mu, 0.0), "mu", "a number >= 0")
    need(errors.is_int(config.n_rays, 3, max_rays), "n_rays", f"an int in [3, {max_rays}]")
    std = config.residual_std
    need(isinstance(std, (tuple, list)) and len(std) == 6
         and all(errors.is_real(s, 0.0, open_low=True) for s in std), "residual_std",
         "six positive numbers (Nm)")
    object.__setattr__(config, "residual_std", tuple(float(s) for s in std))
    need(errors.is_int(config.residual_samples, 1), "residual_samples", "an int >= 1")
    need(isinstance(config.admissible, bool), "admissible", "a bool")
    need(isinstance(config.unexplored, bool), "unexplored", "a bool")
    need(errors.is_real(config.unexplored_probe_m, 0.0), "unexplored_probe_m", ">= 0 (m)")
    need(isinstance(config.link_estimator, bool), "link_estimator", "a bool")
    need(isinstance(config.link_estimator_checkpoint, str), "link_estimator_checkpoint",
         "a directory path ('' = the shipped checkpoint)")
    need(errors.is_real(config.link_estimator_floor, 0.0, 1.0, open_low=True),
         "link_estimator_floor", "in (0, 1]")


def no_signals(name: str) -> str:
    """The error of localizer `contact=<name>` on a backend that records no joint signals."""
    return (f"contact={name} needs a backend with joint signals (backend=mjx); the geometric "
            "backend records none")


def load_link_estimator(config) -> link_estimator.LinkEstimator | None:
    """The estimator of config.link_estimator_checkpoint ("" = the shipped one) where
    config.link_estimator is on, else None."""
    if not config.link_estimator:
        return None
    return link_estimator.load(config.link_estimator_checkpoint or None)


def link_prior(estimator, residual, q, floor: float) -> jax.Array:
    """(7,) per-link prior of one window: floor + (1 − floor) p_L from the estimator (links
    1..6, 0 for the base), uniform ones where estimator is None."""
    if estimator is None:
        return jnp.ones(N_LINKS, jnp.float32)
    return estimator.link_weights(residual, q, floor)


def check_signals(name: str, signals, estimator) -> None:
    """Raise ValueError unless the (B, W, ·) joint-signal window can be read by localizer
    `name`: W >= 1, at least the estimator's window where there is one, finite q, qd and
    residual (where concrete)."""
    window = signals.residual.shape[-2]
    if window == 0:
        raise ValueError(no_signals(name))
    if estimator is not None and window < estimator.config.window:
        raise ValueError(f"the link estimator reads {estimator.config.window} "
                         f"residual samples; the backend's window has {window}")
    for field in ("q", "qd", "residual"):
        errors.check_finite(f"execution.signals.{field}", getattr(signals, field))


__all__ = ["N_LINKS", "UNEXPLORED_PROBE_M", "check_settings", "check_signals", "link_prior",
           "load_link_estimator", "no_signals"]
