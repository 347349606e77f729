"""Hydra schemas for `conf/` and their conversion into plain frozen dataclasses.

Only `experiments/` knows Hydra. The schemas here are registered in Hydra's ConfigStore so that
every yaml file and every command-line override is checked against them: an unknown key or a
value of the wrong type fails at composition with an error naming the key. `to_spec(cfg)` turns
the composed DictConfig into `RunSpec`, a tree of frozen dataclasses holding only plain Python
values (str, int, float), which is what the library is given.

Layout (Hydra's config-group pattern)::

    conf/config.yaml            defaults: base_config, groups, _self_, experiment
    conf/<group>/<option>.yaml  defaults: [<group>_schema, _self_], then the option's values
    conf/experiment/<name>.yaml # @package _global_ presets (quickstart, table1)

The schema defaults below are the documented defaults; the yaml files restate them with the
reason for each value (tests/experiments/test_config.py checks that the two agree).
"""

from __future__ import annotations

import copy
import dataclasses
import enum
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig, OmegaConf

CONFIG_DIR = Path(__file__).resolve().parent.parent / "conf"
"""Absolute path of the repository's `conf/` tree (for `hydra.main` and the compose API)."""


class DomainName(enum.Enum):
    pipes = "pipes"
    shelf = "shelf"
    empty = "empty"  # the cabinet and its target only: fast tests and demos


class PlannerName(enum.Enum):
    chs = "chs"
    cmax = "cmax"
    wunknown = "wunknown"


class PredictorName(enum.Enum):
    none = "none"
    cnn = "cnn"
    diffusion = "diffusion"


class BackendName(enum.Enum):
    geometric = "geometric"


# --------------------------------------------------------------------------------------------
# Hydra schemas (mutable: Hydra merges yaml and overrides into them). Reasons for the defaults
# are in the yaml files next to each value.


@dataclass
class DomainConfig:
    name: DomainName = MISSING


@dataclass
class PlannerConfig:
    name: PlannerName = MISSING
    eps: float = 2.0
    alpha: float = 10.0
    beta: float = 1.0
    cmax_delta: int = 3
    cmax_penalty: float = 100.0
    occupied_threshold: float = 0.8
    resolution_rad: Optional[float] = None
    pop_batch: int = 64
    capacity: int = 65536


@dataclass
class PredictorConfig:
    name: PredictorName = MISSING


@dataclass
class BackendConfig:
    name: BackendName = MISSING
    joint_speed: float = 0.3
    joint_accel: float = 1.0
    settle_s: float = 1.0
    contact_noise_m: float = 0.03


@dataclass
class LoopConfig:
    max_iters: int = 20
    plan_timeout_s: float = 5.0


@dataclass
class Config:
    domain: DomainConfig = MISSING
    planner: PlannerConfig = MISSING
    predictor: PredictorConfig = MISSING
    backend: BackendConfig = MISSING
    seed: int = 0
    n_scenes: int = 4
    batch_size: int = 4
    devices: Optional[int] = None
    loop: LoopConfig = field(default_factory=LoopConfig)
    output_dir: str = "${hydra:runtime.output_dir}"


GROUP_SCHEMAS: dict[str, type] = {
    "domain": DomainConfig,
    "planner": PlannerConfig,
    "predictor": PredictorConfig,
    "backend": BackendConfig,
}


def register_configs() -> None:
    """Store the schemas in Hydra's ConfigStore (idempotent).

    Root schema `base_config`; group schemas `<group>/<group>_schema` (e.g. `planner_schema`),
    which each option's yaml names first in its defaults list.
    """
    cs = ConfigStore.instance()
    cs.store(name="base_config", node=Config)
    for group, node in GROUP_SCHEMAS.items():
        cs.store(group=group, name=f"{group}_schema", node=node)


register_configs()


# --------------------------------------------------------------------------------------------
# What the library receives: frozen, plain values, no Hydra/OmegaConf objects.


@dataclass(frozen=True)
class DomainSpec:
    name: str


@dataclass(frozen=True)
class PlannerSpec:
    """Planner variant and Weighted A* settings.

    name: chs | cmax | wunknown. eps: WA* heuristic weight. alpha: CHS weight (cost alpha / P).
    beta: occupancy-penalty weight. cmax_delta: CMAX hypersphere radius in lattice cells.
    cmax_penalty: CMAX inflated cost. occupied_threshold: p above which a voxel is occupied (Ŵ).
    resolution_rad: lattice step. pop_batch: nodes popped per search step. capacity: node table
    size per scene.
    """

    name: str
    eps: float
    alpha: float
    beta: float
    cmax_delta: int
    cmax_penalty: float
    occupied_threshold: float
    resolution_rad: float | None
    pop_batch: int
    capacity: int


@dataclass(frozen=True)
class PredictorSpec:
    name: str


@dataclass(frozen=True)
class BackendSpec:
    name: str
    joint_speed: float
    joint_accel: float
    settle_s: float
    contact_noise_m: float


@dataclass(frozen=True)
class LoopSpec:
    max_iters: int
    plan_timeout_s: float


@dataclass(frozen=True)
class RunSpec:
    """One job: `n_scenes` scenes of one domain, solved `batch_size` at a time."""

    seed: int
    n_scenes: int
    batch_size: int
    devices: int | None  # local devices the scenes of a batch are split across; None = all
    output_dir: str
    loop: LoopSpec
    domain: DomainSpec
    planner: PlannerSpec
    predictor: PredictorSpec
    backend: BackendSpec


def _check(ok: bool, key: str, value: Any, need: str) -> None:
    if not ok:
        raise ValueError(f"config key {key}={value!r}: must be {need}")


def _validate(spec: RunSpec) -> None:
    p, b, lp = spec.planner, spec.backend, spec.loop
    _check(spec.seed >= 0, "seed", spec.seed, ">= 0")
    _check(spec.n_scenes >= 1, "n_scenes", spec.n_scenes, ">= 1")
    _check(spec.batch_size >= 1, "batch_size", spec.batch_size, ">= 1")
    _check(spec.devices is None or spec.devices >= 1, "devices", spec.devices,
           ">= 1 or null (every local device)")
    _check(lp.max_iters >= 1, "loop.max_iters", lp.max_iters, ">= 1")
    _check(lp.plan_timeout_s > 0, "loop.plan_timeout_s", lp.plan_timeout_s, "> 0")
    _check(p.eps >= 1.0, "planner.eps", p.eps, ">= 1 (WA* weight)")
    _check(p.alpha >= 0, "planner.alpha", p.alpha, ">= 0")
    _check(p.beta >= 0, "planner.beta", p.beta, ">= 0")
    _check(p.cmax_delta >= 0, "planner.cmax_delta", p.cmax_delta, ">= 0")
    _check(p.cmax_penalty >= 0, "planner.cmax_penalty", p.cmax_penalty, ">= 0")
    _check(0.0 <= p.occupied_threshold <= 1.0, "planner.occupied_threshold",
           p.occupied_threshold, "in [0, 1]")
    _check(p.resolution_rad is None or p.resolution_rad > 0, "planner.resolution_rad",
           p.resolution_rad, "> 0 or null (per-joint default)")
    _check(p.pop_batch >= 1, "planner.pop_batch", p.pop_batch, ">= 1")
    _check(p.capacity >= p.pop_batch, "planner.capacity", p.capacity,
           f">= planner.pop_batch ({p.pop_batch})")
    _check(b.joint_speed > 0, "backend.joint_speed", b.joint_speed, "> 0")
    _check(b.joint_accel > 0, "backend.joint_accel", b.joint_accel, "> 0")
    _check(b.settle_s >= 0, "backend.settle_s", b.settle_s, ">= 0")
    _check(b.contact_noise_m >= 0, "backend.contact_noise_m", b.contact_noise_m, ">= 0")
    for key, value in _float_fields(spec):
        _check(math.isfinite(value), key, value, "finite")


def _float_fields(spec: RunSpec):
    for part in ("loop", "planner", "backend"):
        node = getattr(spec, part)
        for f in dataclasses.fields(node):
            value = getattr(node, f.name)
            if isinstance(value, float):
                yield f"{part}.{f.name}", value


def _plain(value: Any) -> Any:
    return value.value if isinstance(value, enum.Enum) else value


def _freeze(node: DictConfig, cls: type, prefix: str):
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(node.keys()) - set(names))
    if unknown:  # only reachable through `+key=value`, which bypasses the schema
        raise ValueError(f"unknown config key {prefix}.{unknown[0]} (known: {', '.join(names)})")
    absent = [n for n in names if n not in node]
    if absent:  # schema and spec drifted apart: a programming error, caught by the tests
        raise ValueError(f"config section {prefix!r} lacks {absent[0]!r} that {cls.__name__} needs")
    return cls(**{name: _plain(node[name]) for name in names})


def to_spec(cfg: DictConfig, output_dir: str | None = None) -> RunSpec:
    """Composed Hydra config -> validated `RunSpec` of plain frozen dataclasses.

    `output_dir` replaces `cfg.output_dir` (whose default, `${hydra:runtime.output_dir}`, only
    resolves inside a running Hydra job). Raises ValueError naming the key for missing values
    and out-of-range values.
    """
    cfg = copy.deepcopy(cfg)
    if output_dir is not None:
        cfg.output_dir = str(output_dir)
    try:
        cfg.output_dir = str(cfg.output_dir)
    except Exception as e:  # `${hydra:runtime.output_dir}` outside a running Hydra job
        raw = OmegaConf.to_container(cfg, resolve=False)["output_dir"]
        raise ValueError(f"config key output_dir={raw!r} cannot be resolved outside a running "
                         "Hydra job; pass to_spec(cfg, output_dir=...)") from e
    missing = sorted(OmegaConf.missing_keys(cfg))
    if missing:
        raise ValueError(f"config keys have no value: {', '.join(missing)}")
    out = cfg.output_dir
    spec = RunSpec(
        seed=int(cfg.seed),
        n_scenes=int(cfg.n_scenes),
        batch_size=int(cfg.batch_size),
        devices=None if cfg.devices is None else int(cfg.devices),
        output_dir=out,
        loop=_freeze(cfg.loop, LoopSpec, "loop"),
        domain=_freeze(cfg.domain, DomainSpec, "domain"),
        planner=_freeze(cfg.planner, PlannerSpec, "planner"),
        predictor=_freeze(cfg.predictor, PredictorSpec, "predictor"),
        backend=_freeze(cfg.backend, BackendSpec, "backend"),
    )
    _validate(spec)
    return spec


def resume_key(spec: RunSpec) -> dict[str, Any]:
    """The settings a job's trials depend on, for `TrialStore(dir, meta=resume_key(spec))`.

    Leaves out what may change when a job is resumed or extended: output_dir, n_scenes (more
    scenes can be added later), batch_size and devices (batching and placement do not change a
    trial's outcome).
    """
    key = dataclasses.asdict(spec)
    for name in ("output_dir", "n_scenes", "batch_size", "devices"):
        del key[name]
    return key
