"""Hydra schemas for `conf/`, derived from the library's frozen dataclasses, and `to_spec`.

Only `experiments/` knows Hydra. Every setting has one home: the library dataclass that holds
its default, its documentation and its validation. The schemas below are made from those
dataclasses (same field names, types and defaults) and registered in Hydra's ConfigStore, so
every yaml file and command-line override is type-checked at composition; `to_spec(cfg)` then
builds the library dataclasses from the composed config, which validate the values.

    config section       library dataclass (defaults, reasons, validation)
    loop:                blindjax.loop.LoopConfig, its `search` (blindjax.planning.search.
                         SearchSettings) flattened in: loop.eps, loop.pop_batch, ...,
                         loop.plan_timeout_s (timeout_s), loop.plan_max_expansions
    planner: (group)     the planner's settings, e.g. blindjax.planning.chs.CHSConfig
    backend: (group)     the backend's settings, e.g. blindjax.sim.GeometricConfig
    contact: (group)     the localizer's settings, e.g. blindjax.contact.OracleConfig
    predictor: (group)   the predictor's settings, e.g. blindjax.occupancy.NoPredictorConfig
    domain: (group)      a scene domain's settings, e.g. blindjax.world.scenes.PipesConfig;
                         `domain.preset=v1` starts from a named preset instead of the
                         defaults, and a knob set explicitly overrides either

Layout (Hydra's config-group pattern)::

    conf/config.yaml            defaults: base_config, groups, _self_, experiment
    conf/<group>/<option>.yaml  defaults: [<schema>, _self_], then the option's values
    conf/experiment/<name>.yaml # @package _global_ presets (quickstart, table1)

`python -m experiments.run --cfg job` prints the composed configuration with every default.
"""

from __future__ import annotations

import copy
import dataclasses
import importlib
import pathlib
import typing
from dataclasses import dataclass, field
from typing import Any, List, Optional

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig, ListConfig, OmegaConf

from blindjax import resources
from blindjax.errors import ConfigError
from blindjax.hardware.scene import parse_yaml
from blindjax.loop import LoopConfig
from blindjax.occupancy import checkpoint as ckpt
from blindjax.occupancy.kinds import KINDS
from blindjax.planning.search import SETTINGS_FIELDS, SearchSettings
from blindjax.stages import BACKENDS, LOCALIZERS, PLANNERS, PREDICTORS
from blindjax.training_data import DataConfig
from blindjax.world import scenes as scene_lib

CONFIG_DIR = resources.conf_dir()
"""Absolute path of the `conf/` tree (for `hydra.main` and the compose API): the repository's,
an installed wheel's copy, or $BLINDJAX_CONF (`blindjax.resources`)."""

STAGE_GROUPS = {"planner": PLANNERS, "backend": BACKENDS, "contact": LOCALIZERS,
                "predictor": PREDICTORS}
"""Config groups whose options are registered stages (`blindjax.stages`): option `<name>` has
schema `<group>/<name>_schema`, made from the stage's settings dataclass."""


# --------------------------------------------------------------------------------------------
# Schemas derived from the library's dataclasses


def _schema_type(hint):
    """The OmegaConf-compatible annotation of a library field's type hint."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)) and \
            type(None) in args:
        inner = [a for a in args if a is not type(None)]
        return Optional[_schema_type(inner[0])]
    if origin is tuple:  # tuple[float, ...] -> a list in yaml, a tuple again in to_spec
        return List[args[0]]
    return hint


def _config_fields(cls) -> list[dataclasses.Field]:
    """The fields of a settings dataclass that are plain values (nested dataclasses excluded)."""
    return [f for f in dataclasses.fields(cls) if not dataclasses.is_dataclass(f.default)]


def schema_of(cls, schema_name: str, rename: dict[str, str] | None = None,
              with_name: bool = False, exclude: tuple[str, ...] = ()) -> type:
    """A mutable dataclass with `cls`'s plain fields, types and defaults, for the ConfigStore.

    rename: library field -> config key. with_name: add a `name` key (the group's option).
    """
    rename = rename or {}
    hints = typing.get_type_hints(cls)
    fields = [("name", str, field(default=MISSING))] if with_name else []
    for f in _config_fields(cls):
        if f.name in exclude:
            continue
        key = rename.get(f.name, f.name)
        default = MISSING if key == "name" else f.default
        fields.append((key, _schema_type(hints[f.name]), field(default=default)))
    return dataclasses.make_dataclass(schema_name, fields)


SEARCH_KEYS = {"timeout_s": "plan_timeout_s", "max_expansions": "plan_max_expansions"}
"""SearchSettings field -> its `loop.` key, where the two differ."""


def _loop_schema() -> type:
    """`loop:`: LoopConfig's plain fields with its SearchSettings flattened in (one level of
    keys for the user: loop.eps, loop.plan_timeout_s, ...)."""
    search = schema_of(SearchSettings, "SearchPart", rename=SEARCH_KEYS)
    rest = schema_of(LoopConfig, "LoopPart")
    fields = [(f.name, f.type, field(default=f.default))
              for cls in (rest, search) for f in dataclasses.fields(cls)]
    return dataclasses.make_dataclass("LoopSchema", fields)


LoopSchema = _loop_schema()


def domain_schema_of(cls, schema_name: str) -> type:
    """The domain group's schema: `name`, `preset` and every knob of `cls`, each defaulting to
    None ("the preset's or the dataclass's value"), so that a preset and explicit overrides
    compose without restating the library's defaults."""
    hints = typing.get_type_hints(cls)
    fields = [("name", str, field(default=MISSING)), ("preset", Optional[str], field(default=None)),
              ("source", Optional[str], field(default=None))]
    fields += [(f.name, Optional[_schema_type(hints[f.name])], field(default=None))
               for f in _config_fields(cls)]
    return dataclasses.make_dataclass(schema_name, fields)


def _store_domain_schema(name: str) -> type:
    cls = scene_lib.get_domain(name).config_class
    schema = domain_schema_of(cls, f"{name.title()}DomainSchema")
    ConfigStore.instance().store(group="domain", name=f"{name}_schema", node=schema)
    return schema


def load_domain(source: str) -> str:
    """Import a domain defined outside blindjax, `source` = "module:ATTR" (ATTR a
    `blindjax.world.scenes.Domain`, registered here if its module did not), and make it a
    `domain` option of every entry point; returns its name. ConfigError if it cannot."""
    module_name, sep, attr = source.partition(":")
    if not sep or not module_name or not attr:
        raise SettingError("domain", source, "a domain name or module:ATTR")
    try:
        domain = getattr(importlib.import_module(module_name), attr)
    except (ImportError, AttributeError) as e:
        raise SettingError("domain", source, "importable", message=(
            f"config key domain={source!r}: cannot load it: {type(e).__name__}: {e}")) from e
    if not isinstance(domain, scene_lib.Domain):
        raise SettingError("domain", source, f"a Domain, not a {type(domain).__name__}")
    if domain.name not in scene_lib.domain_names():
        scene_lib.register_domain(domain)
    elif scene_lib.get_domain(domain.name) is not domain:
        raise SettingError("domain", source, f"a new name ({domain.name!r} is taken)")
    schema = _store_domain_schema(domain.name)
    ConfigStore.instance().store(group="domain", name=domain.name,
                                 node=schema(name=domain.name, source=source))
    return domain.name


def domain_arguments(argv: list[str]) -> list[str]:
    """The command line with `domain=module:ATTR` (a list of them in a sweep) loaded by
    `load_domain` and replaced by the domains' names."""
    out = []
    for arg in argv:
        key, sep, value = arg.partition("=")
        if key.lstrip("+") == "domain" and sep and ":" in value:
            value = ",".join(load_domain(v) if ":" in v else v for v in value.split(","))
            arg = f"{key}={value}"
        out.append(arg)
    return out


@dataclass
class RobotSchema:
    host: Optional[str] = None  # backend=rtde: the controller's address (robot.host=...)


@dataclass
class Config:
    domain: Any = MISSING
    planner: Any = MISSING
    predictor: Any = MISSING
    backend: Any = MISSING
    contact: Any = MISSING
    seed: int = 0
    n_scenes: int = 4
    batch_size: int = 4
    devices: Optional[int] = None
    loop: LoopSchema = field(default_factory=LoopSchema)
    output_dir: str = "${hydra:runtime.output_dir}"
    scene: Any = None  # scene=<name>: conf/scene/<name>.yaml, a real scene (blindjax.hardware.scene)
    scene_file: Optional[str] = None  # scene=PATH.yaml on the command line: a scene file by path
    robot: RobotSchema = field(default_factory=RobotSchema)


def _app_schema(name: str, groups: tuple[str, ...], keys: list[tuple[str, Any, Any]],
                *classes) -> type:
    """The root schema of an entry point other than `run`: its config groups (composed from
    the same conf/ groups as `run`), its own keys (name, type, default) and the plain fields
    of `classes` (their library defaults), all at the top level."""
    fields = [(g, Any, field(default=MISSING)) for g in groups]
    fields += [(k, t, field(default_factory=lambda d=d: list(d)) if isinstance(d, (list, tuple))
                else field(default_factory=type(d)) if dataclasses.is_dataclass(d)
                else field(default=d)) for k, t, d in keys]
    for cls in classes:
        hints = typing.get_type_hints(cls)
        fields += [(f.name, _schema_type(hints[f.name]), field(default=f.default))
                   for f in _config_fields(cls)]
    return dataclasses.make_dataclass(name, fields)


@dataclass
class MarkSchema:
    """The loop's contact-mark keys (`loop.contact_mark`, `loop.contact_mark_radius_m`), which
    the training data follows: the same keys and defaults as `experiments.run`'s."""

    contact_mark: str = LoopConfig.contact_mark
    contact_mark_radius_m: float = LoopConfig.contact_mark_radius_m


GEN_DATA_KEYS = [("n", int, 1024), ("val", Optional[int], None), ("test", Optional[int], None),
                 ("seed", int, 0), ("batch", int, 64), ("shard", int, 1024),
                 ("out", str, "${hydra:runtime.output_dir}"), ("loop", MarkSchema, MarkSchema())]
"""gen_data's own keys: samples per split (val/test null: max(batch, n/16)), the seed, samples
per jitted call, samples per shard file, the data root (default: the job's run directory;
`out=data/predictors` is where `train` looks by default, git-ignored), and the loop's
contact-mark keys the partial maps follow (`loop.contact_mark=...`, as for `run`)."""

TRAIN_KEYS = [("data", str, "data/predictors"), ("epochs", int, 40), ("batch", int, 32),
              ("lr", float, 1e-3), ("patience", int, 4), ("widths", List[int], (16, 32, 48, 64)),
              ("kernels", List[int], (7, 5, 3)), ("n_points", int, 4),
              ("entropy_weight", float, 0.01), ("max_minutes", float, 9.0), ("seed", int, 0),
              ("state", str, "results/device/train"),
              ("out", str, "${hydra:runtime.output_dir}/checkpoints"),
              ("results", str, "${hydra:runtime.output_dir}"),
              ("eval_scenes", int, 32), ("eval_samples", int, 8), ("test_limit", int, 256),
              ("test_samples", int, 50), ("steps", int, 10), ("guidance", float, 2.0),
              ("chunk", int, 4), ("cond_dropout", float, 0.15), ("train_limit", int, 0),
              ("init", Optional[str], None), ("select", str, "score")]
"""train's own keys (experiments/train.py documents them). `out` and `results` default to the
Hydra run directory: training never overwrites the shipped checkpoints unless told to
(`out=results/checkpoints results=results`)."""


SCENE_STATS_KEYS = [("scenes", int, 16), ("seed", int, 0), ("plan", bool, True),
                    ("plan_timeout_s", float, 60.0), ("capacity", int, 2 ** 18),
                    ("chunk", Optional[int], None), ("out", str, "${hydra:runtime.output_dir}"),
                    ("figure", bool, True)]
"""scene_stats' own keys (experiments/scene_stats.py documents them)."""

CONTACT_EVAL_KEYS = [("source", str, "loop"), ("contacts", int, 200), ("seed", int, 0),
                     ("batch", int, 25), ("particles", int, 250),
                     ("variants", List[str], ("none", "admissible only", "unexplored only",
                                              "link_estimator only", "admissible+unexplored",
                                              "all")),
                     ("estimators", List[str], ("cpf", "posterior")),
                     ("out", str, "${hydra:runtime.output_dir}"), ("figure", bool, True)]
"""contact_eval's own keys (experiments/contact_eval.py documents them; `variants` are
contact_eval.VARIANTS, which a test holds equal)."""


def register_configs() -> None:
    """Store the schemas in Hydra's ConfigStore (idempotent): the root `base_config`,
    `domain/<domain>_schema` and `<group>/<option>_schema` for every registered planner,
    backend, localizer and predictor."""
    cs = ConfigStore.instance()
    cs.store(name="base_config", node=Config)
    cs.store(name="gen_data_config", node=_app_schema("GenDataConfig", ("domain",),
                                                      GEN_DATA_KEYS, DataConfig))
    cs.store(name="train_config", node=_app_schema(
        "TrainConfig", ("domain", "predictor"),
        TRAIN_KEYS))
    cs.store(name="scene_stats_config", node=_app_schema("SceneStatsConfig", ("domain",),
                                                         SCENE_STATS_KEYS))
    cs.store(name="contact_eval_config", node=_app_schema("ContactEvalConfig", ("domain",),
                                                          CONTACT_EVAL_KEYS))
    for name in scene_lib.domain_names():
        _store_domain_schema(name)
    for group, registry in STAGE_GROUPS.items():
        for name in registry.names():
            schema = schema_of(registry.get(name).config, f"{name.title()}Schema", with_name=True)
            cs.store(group=group, name=f"{name}_schema", node=schema)


register_configs()


# --------------------------------------------------------------------------------------------
# What the library receives: frozen dataclasses of plain values, no Hydra/OmegaConf objects.


@dataclass(frozen=True)
class StageSpec:
    """A registered stage: its name and its settings dataclass."""

    name: str
    config: Any


@dataclass(frozen=True)
class RunSpec:
    """One job: `n_scenes` scenes of one domain, solved `batch_size` at a time.

    devices: local devices the scenes of a batch are split across (None = all). domain: the
    scene domain's name, domain_config its settings (e.g. `PipesConfig`). loop: the loop's
    settings. planner, backend, contact, predictor: the stages.
    """

    seed: int
    n_scenes: int
    batch_size: int
    devices: int | None
    output_dir: str
    domain: str
    domain_config: Any
    loop: LoopConfig
    planner: StageSpec
    backend: StageSpec
    contact: StageSpec
    predictor: StageSpec
    scene: Any = None  # a real scene's mapping (blindjax.hardware.scene) or None: sampled scenes


def _check(ok: bool, key: str, value: Any, need: str) -> None:
    if not ok:
        raise ValueError(f"config key {key}={value!r}: must be {need}")


def _plain_mapping(node):
    """A config node as plain dicts and lists (a scene file's content)."""
    return OmegaConf.to_container(node, resolve=True) if isinstance(node, DictConfig) else node


def _plain(value):
    if isinstance(value, (ListConfig, list, tuple)):
        return tuple(_plain(v) for v in value)
    return value


class SettingError(ConfigError):
    """A setting refused here, its message naming the config key (`group.key=value: ...`)."""

    def __init__(self, key: str, value, need: str, message: str | None = None):
        super().__init__(key, value, need)
        self.args = (message or f"config key {key}={value!r}: must be {need}",)


def build_settings(cls, node: DictConfig, prefix: str, rename: dict[str, str] | None = None,
           **extra):
    """`cls(**values of node)`, with ConfigError turned into an error naming the config key."""
    rename = rename or {}
    keys = {rename.get(f.name, f.name): f.name for f in _config_fields(cls)}
    allowed = set(keys) | {"name"}
    def full(key):  # prefix "": the keys are top-level
        return f"{prefix}.{key}" if prefix else key

    unknown = sorted(set(node.keys()) - allowed)
    if unknown:  # only reachable through `+key=value`, which bypasses the schema
        raise SettingError(full(unknown[0]), node[unknown[0]], "a known key", message=(
            f"unknown config key {full(unknown[0])} (known: {', '.join(sorted(allowed))})"))
    values = {keys[k]: _plain(node[k]) for k in node.keys() if k in keys}  # `name` names the option
    try:
        return cls(**values, **extra)
    except ConfigError as e:
        key = {v: k for k, v in keys.items()}.get(e.field, e.field)
        raise SettingError(full(key), e.value, e.need) from e


def _loop_config(node: DictConfig) -> LoopConfig:
    """LoopConfig from `loop:`, its search keys gathered into its SearchSettings."""
    search_keys = {SEARCH_KEYS.get(f, f) for f in SETTINGS_FIELDS}
    search = build_settings(SearchSettings, {k: node[k] for k in node.keys() if k in search_keys},
                    "loop", rename=SEARCH_KEYS)
    return build_settings(LoopConfig, {k: node[k] for k in node.keys() if k not in search_keys}, "loop",
                  search=search)


def domain_config_of(node: DictConfig):
    """The domain's settings: its preset (or defaults) with the knobs set in `node`."""
    if node.get("source") and str(node.name) not in scene_lib.domain_names():
        load_domain(str(node.source))  # a job in a fresh process (a launcher's)
    dom = scene_lib.get_domain(str(node.name))  # an unknown domain names the registered ones
    if node.preset is not None and node.preset not in dom.presets:
        raise SettingError("domain.preset", node.preset, f"one of {', '.join(sorted(dom.presets))}")
    base = dom.config_class() if node.preset is None else scene_lib.preset(dom.name, node.preset)
    keys = {f.name for f in _config_fields(dom.config_class)}
    unknown = sorted(set(node.keys()) - keys - {"name", "preset", "source"})
    if unknown:
        raise SettingError(f"domain.{unknown[0]}", node[unknown[0]], "a known key", message=(
            f"unknown config key domain.{unknown[0]} (known: {', '.join(sorted(keys))})"))
    values = {k: _plain(node[k]) for k in keys if node.get(k) is not None}
    try:
        return dataclasses.replace(base, **values)
    except ConfigError as e:
        raise SettingError(f"domain.{e.field}", e.value, e.need) from e


def _stage(group: str, node: DictConfig) -> StageSpec:
    entry = STAGE_GROUPS[group].get(str(node.name))
    return StageSpec(entry.name, build_settings(entry.config, node, group))


def to_spec(cfg: DictConfig, output_dir: str | None = None) -> RunSpec:
    """Composed Hydra config -> validated `RunSpec` of plain frozen dataclasses.

    `output_dir` replaces `cfg.output_dir` (whose default, `${hydra:runtime.output_dir}`, only
    resolves inside a running Hydra job). Raises ValueError naming the key for missing and
    out-of-range values, and naming the registered choices for an unknown stage.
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
    _check(cfg.seed >= 0, "seed", cfg.seed, ">= 0")
    _check(cfg.n_scenes >= 1, "n_scenes", cfg.n_scenes, ">= 1")
    _check(cfg.batch_size >= 1, "batch_size", cfg.batch_size, ">= 1")
    _check(cfg.devices is None or cfg.devices >= 1, "devices", cfg.devices,
           ">= 1 or null (every local device)")
    domain_config = domain_config_of(cfg.domain)
    backend = _stage("backend", cfg.backend)
    if cfg.robot.host is not None:
        _check(hasattr(backend.config, "host"), "robot.host", cfg.robot.host,
               f"used with a backend that has a host (backend=rtde), not backend={backend.name}")
        backend = StageSpec(backend.name, dataclasses.replace(backend.config, host=str(cfg.robot.host)))
    return RunSpec(
        seed=int(cfg.seed), n_scenes=int(cfg.n_scenes), batch_size=int(cfg.batch_size),
        devices=None if cfg.devices is None else int(cfg.devices), output_dir=cfg.output_dir,
        domain=str(cfg.domain.name), domain_config=domain_config,
        loop=_loop_config(cfg.loop), planner=_stage("planner", cfg.planner),
        backend=backend, contact=_stage("contact", cfg.contact),
        predictor=_stage("predictor", cfg.predictor),
        scene=_scene(cfg))


def _scene(cfg: DictConfig):
    """The real scene's mapping: the `scene` group's content, or the file `scene_file` names
    (its path kept as `name`, so that errors and the resume key name it); None for sampled
    scenes."""
    if cfg.scene_file is not None:
        _check(cfg.scene is None, "scene_file", cfg.scene_file, "given without scene=<name> (one scene)")
        return dict(parse_yaml(cfg.scene_file), name=str(cfg.scene_file))
    return None if cfg.scene is None else _plain_mapping(cfg.scene)


def resume_key(spec: RunSpec) -> dict[str, Any]:
    """The settings a job's trials depend on, for `TrialStore(dir, meta=resume_key(spec))`.

    Leaves out what may change when a job is resumed or extended: output_dir, n_scenes (more
    scenes can be added later), batch_size and devices (batching and placement do not change a
    trial's outcome). Adds a learned predictor's `weights_sha256` (`checkpoint.weights_digest`
    of the checkpoint it loads), since the shipped one can change under the same settings.
    """
    key = dataclasses.asdict(spec)
    for name in ("output_dir", "n_scenes", "batch_size", "devices"):
        del key[name]
    if spec.predictor.name in KINDS:  # the weights too: a shipped checkpoint can be replaced
        path = ckpt.checkpoint_path(spec.predictor.name, spec.domain,
                                    spec.predictor.config.checkpoint)
        key["predictor"]["weights_sha256"] = ckpt.weights_digest(path)
    return key


def unused_settings(planner: str, predictor: str) -> frozenset[str]:
    """Paths of `resume_key` that a job records but its trials do not depend on: c_W's weight
    where CHS or CMAX plan without a predictor (their `occupancy(with_predictor=False)` is
    None: the map is not read). A resumed job and `experiments.stale_jobs` leave them out."""
    if predictor == "none" and planner in ("chs", "cmax"):
        return frozenset({"planner.config.beta"})
    return frozenset()


def _config_dirs(argv: list[str]) -> list[pathlib.Path]:
    """conf/ and the directories a command line adds to Hydra's search path (`--config-dir`,
    `-cd`, `hydra.searchpath=[file://DIR,...]` or plain paths; `pkg://` entries are skipped)."""
    dirs = [pathlib.Path(CONFIG_DIR)]
    args = iter(argv)
    for arg in args:
        if arg in ("--config-dir", "-cd"):
            dirs.append(pathlib.Path(next(args, ".")))
        elif arg.startswith("--config-dir="):
            dirs.append(pathlib.Path(arg.partition("=")[2]))
        elif arg.lstrip("+").startswith("hydra.searchpath="):
            for entry in arg.partition("=")[2].strip("[]").split(","):
                entry = entry.strip().strip("'\"")
                if entry.startswith("file://"):
                    dirs.append(pathlib.Path(entry[len("file://"):]))
                elif entry and "://" not in entry:
                    dirs.append(pathlib.Path(entry))
    return [d for d in dirs if d.is_dir()]


class ConfigFileError(ValueError):
    """A config file that Hydra would compose is malformed (the message names file and line)."""


def check_config_yaml(argv: list[str]) -> None:
    """Parse every YAML file that Hydra may compose for this command line, so that a malformed
    one is refused in one line naming its file, line and column (ConfigFileError), not by the
    YAML parser's traceback from inside Hydra's composition."""
    for d in _config_dirs(argv):
        for path in sorted(d.rglob("*.yaml")):
            parse_yaml(path, error=ConfigFileError)
