"""Scene domains: the sink cabinet with pipes and the cluttered bookshelf (paper Sec. V).

    scenes = sample("pipes", jax.random.key(0), 64)   # batched Scenes pytree
    scene = sample_one("pipes", int(scenes.seeds[3]))  # == scenes.take(3)
    xml = scenes.mjcf(3)                               # UR10e + scene 3 for MuJoCo / MJX
    tight = sample("pipes", jax.random.key(0), 64, PipesConfig(clearance=0.02))
    v1 = sample("shelf", jax.random.key(0), 64, preset("shelf", "v1"))

Domains live in a registry (`register_domain`, `domain_names`, `get_domain`); "pipes",
"shelf" and the trivial "empty" (cabinet + valve, for fast tests) are built in. Each domain's
settings dataclass (`get_domain(name).config_class`: `PipesConfig`, `ShelfConfig`,
`EmptyConfig`) holds the knobs of how constrained its scenes are. Its defaults are the
`preset(name, "paper")` of pipes and shelf (calibrated against the paper's CHS row);
`preset(name, "v1")` is the distribution before those settings existed.
"""

from blindjax.world.scenes import pipes as _pipes  # noqa: F401  (registers pipes, empty)
from blindjax.world.scenes import shelf as _shelf  # noqa: F401  (registers shelf)
from blindjax.world.scenes.common import (
    CABINET,
    LABELS,
    ROLE,
    Cabinet,
    Domain,
    Scenes,
    domain_names,
    get_domain,
    preset,
    register_domain,
    scene_mjcf,
)
from blindjax.world.scenes.generate import sample, sample_one, sample_seeds
from blindjax.world.scenes.pipes import EmptyConfig, PipesConfig
from blindjax.world.scenes.settings import CorridorConfig
from blindjax.world.scenes.shelf import ShelfConfig


def render_scene(*args, **kwargs):
    """See `blindjax.world.scenes.render.render_scene` (imports MuJoCo's renderer lazily)."""
    from blindjax.world.scenes.render import render_scene as _render

    return _render(*args, **kwargs)


__all__ = [
    "CABINET", "LABELS", "ROLE", "Cabinet", "CorridorConfig", "Domain", "EmptyConfig",
    "PipesConfig", "Scenes", "ShelfConfig", "domain_names", "get_domain", "preset",
    "register_domain", "render_scene", "sample", "sample_one", "sample_seeds", "scene_mjcf",
]
