"""Scene difficulty as settings: one frozen dataclass per domain holds every knob that governs
how constrained a scene is, with its default and its validation (`PipesConfig`, `ShelfConfig`,
`EmptyConfig`, all built on `CorridorConfig` below).

The settings are static for jit (hashable); scene i depends only on (seeds[i], settings). Each
domain also names presets (`Domain.presets`, `preset(domain, name)`): "paper" (pipes and
shelf) is the dataclasses' defaults, calibrated against the paper's CHS row; "v1" is the
distribution every result before these settings existed (commit 29a414e) was produced with,
kept so that those results stay reproducible. A new preset is one more entry in the domain
module's `PRESETS`.
"""

import dataclasses
import math

import numpy as np

from blindjax.errors import config_error


def _coerce(cfg) -> None:
    """Type-check every field against its annotation (int or float) and store it as a plain
    Python int / float, so equal settings hash alike and print as yaml would write them."""
    for f in dataclasses.fields(cfg):
        v = getattr(cfg, f.name)
        kind = f.type if isinstance(f.type, str) else f.type.__name__  # str under PEP 563
        if isinstance(v, bool):
            raise config_error(f.name, v, f"a number ({kind})")
        if kind == "int":
            if not isinstance(v, (int, np.integer)):
                raise config_error(f.name, v, "an integer")
            object.__setattr__(cfg, f.name, int(v))
        elif kind == "float":
            if not isinstance(v, (int, float, np.integer, np.floating)) or not math.isfinite(v):
                raise config_error(f.name, v, "a finite number")
            object.__setattr__(cfg, f.name, float(v))


def at_least(cfg, name: str, lo) -> None:
    if getattr(cfg, name) < lo:
        raise config_error(name, getattr(cfg, name), f">= {lo}")


def between(cfg, name: str, lo, hi) -> None:
    if not lo <= getattr(cfg, name) <= hi:
        raise config_error(name, getattr(cfg, name), f"in [{lo}, {hi}]")


def ordered(cfg, lo_name: str, hi_name: str) -> None:
    """ConfigError on hi_name unless getattr(lo_name) <= getattr(hi_name)."""
    lo, hi = getattr(cfg, lo_name), getattr(cfg, hi_name)
    if hi < lo:
        raise config_error(hi_name, hi, f">= {lo_name} ({lo})")


@dataclasses.dataclass(frozen=True)
class CorridorConfig:
    """The settings every domain shares: the free corridor kept around the witness path and
    how that path enters the cabinet.

    clearance: metres every obstacle keeps from the witness path's spheres (at its
      configurations and their midpoints); links 0-2 also stay this far in front of the
      cabinet. It reserves a free tube around the witness path.
    clearance_from_link: the spheres kept clear are those of links >= this (UR10e: 3 forearm,
      4-6 wrists and flange; 0 = the whole arm). Links above it are only kept collision-free
      by the voxel check of the witness path.
    direct_probability: chance that the witness path is a straight insertion (it enters on the
      target's line); otherwise its entry point lies entry_offset or more from that line.
    entry_offset: metres (in y-z) between the entry point and the target's line.
    """

    clearance: float = 0.04
    clearance_from_link: int = 3
    direct_probability: float = 0.35
    entry_offset: float = 0.12

    def __post_init__(self):
        _coerce(self)
        at_least(self, "clearance", 0.0)
        between(self, "clearance_from_link", 0, 6)
        between(self, "direct_probability", 0.0, 1.0)
        at_least(self, "entry_offset", 0.0)

    @property
    def n_variable(self) -> int:
        """Primitive slots a scene holds besides the walls (obstacles and target)."""
        raise NotImplementedError
