"""conf/ composes for every group option; typos and wrong types fail with a clear error."""

import dataclasses
import shutil
import subprocess
import sys
import textwrap

import pytest
from hydra import compose, initialize_config_dir
from hydra.errors import ConfigCompositionException
from omegaconf import OmegaConf

from experiments import config as C

GROUP_OPTIONS = {
    "domain": ["pipes", "shelf", "empty"],
    "planner": ["chs", "cmax", "wunknown"],
    "predictor": ["none", "cnn", "diffusion"],
    "backend": ["geometric"],
}


def compose_conf(overrides=(), config_dir=C.CONFIG_DIR, **kw):
    with initialize_config_dir(config_dir=str(config_dir), version_base="1.3"):
        return compose("config", overrides=list(overrides), **kw)


def error_text(exc: BaseException) -> str:
    """The message Hydra prints: the exception and its causes."""
    parts = []
    while exc is not None:
        parts.append(str(exc))
        exc = exc.__cause__
    return "\n".join(parts)


def test_defaults():
    spec = C.to_spec(compose_conf(), output_dir="out")  # the quickstart preset is the default
    assert spec == C.RunSpec(
        seed=0, n_scenes=2, batch_size=2, devices=None, output_dir="out",
        loop=C.LoopSpec(max_iters=20, plan_timeout_s=5.0),
        domain=C.DomainSpec("pipes"),
        planner=C.PlannerSpec(name="chs", eps=2.0, alpha=10.0, beta=1.0, cmax_delta=3,
                              cmax_penalty=100.0, occupied_threshold=0.8, resolution_rad=None,
                              pop_batch=64, capacity=65536),
        predictor=C.PredictorSpec("none"),
        backend=C.BackendSpec(name="geometric", joint_speed=0.3, joint_accel=1.0, settle_s=1.0,
                              contact_noise_m=0.03))
    with pytest.raises(dataclasses.FrozenInstanceError):
        spec.seed = 1


@pytest.mark.parametrize("group, option",
                         [(g, o) for g, opts in GROUP_OPTIONS.items() for o in opts])
def test_every_group_option_composes(group, option):
    spec = C.to_spec(compose_conf([f"{group}={option}"]), output_dir="out")
    section = getattr(spec, group)
    assert section.name == option and type(section.name) is str
    # Plain values only: the library never sees OmegaConf or enums.
    for f in dataclasses.fields(section):
        assert type(getattr(section, f.name)) in (str, int, float, type(None))


@pytest.mark.parametrize("group", GROUP_OPTIONS)
def test_yaml_defaults_agree_with_the_schema(group):
    """The yaml files restate the schema defaults with reasons; they must not drift apart."""
    schema = C.GROUP_SCHEMAS[group]
    for option in GROUP_OPTIONS[group]:
        node = compose_conf([f"{group}={option}"])[group]
        for f in dataclasses.fields(schema):
            if f.name != "name":
                assert node[f.name] == f.default, (group, option, f.name)


def test_schema_and_spec_have_the_same_fields():
    pairs = [(C.PlannerConfig, C.PlannerSpec), (C.BackendConfig, C.BackendSpec),
             (C.DomainConfig, C.DomainSpec), (C.PredictorConfig, C.PredictorSpec),
             (C.LoopConfig, C.LoopSpec)]
    for schema, spec in pairs:
        assert [f.name for f in dataclasses.fields(schema)] == \
               [f.name for f in dataclasses.fields(spec)]
    top = {f.name for f in dataclasses.fields(C.Config)}
    assert top == {f.name for f in dataclasses.fields(C.RunSpec)}


def test_overrides_are_typed():
    spec = C.to_spec(compose_conf(["planner.eps=3", "n_scenes=10", "loop.max_iters=5",
                                   "backend.joint_speed=0.5", "seed=7"]), output_dir="o")
    assert spec.planner.eps == 3.0 and type(spec.planner.eps) is float
    assert (spec.n_scenes, spec.loop.max_iters, spec.backend.joint_speed, spec.seed) == \
           (10, 5, 0.5, 7)


@pytest.mark.parametrize("override, key", [
    ("planner.epz=3", "planner.epz"),
    ("loop.max_iter=3", "loop.max_iter"),
    ("n_scene=3", "n_scene"),
])
def test_typo_in_override_key_fails(override, key):
    with pytest.raises(ConfigCompositionException, match=f"Could not override '{key}'"):
        compose_conf([override])


@pytest.mark.parametrize("override, key, says", [
    ("planner.eps=abc", "planner.eps", "could not be converted to Float"),
    ("n_scenes=1.5", "n_scenes", "could not be converted to Integer"),
    ("planner.capacity=big", "planner.capacity", "could not be converted to Integer"),
    ("planner.name=astar", "planner.name", "expected one of [chs, cmax, wunknown]"),
    ("domain.name=kitchen", "domain.name", "expected one of [pipes, shelf, empty]"),
])
def test_wrong_type_in_override_fails(override, key, says):
    with pytest.raises(ConfigCompositionException) as info:
        compose_conf([override])
    text = error_text(info.value)
    assert f"full_key: {key}" in text and says in text


def test_unknown_group_option_lists_the_choices():
    with pytest.raises(Exception, match=r"Could not find 'planner/astar'(.|\n)*cmax"):
        compose_conf(["planner=astar"])


def test_typo_or_wrong_type_in_a_yaml_file_fails(tmp_path):
    conf = tmp_path / "conf"
    shutil.copytree(C.CONFIG_DIR, conf)
    chs = conf / "planner" / "chs.yaml"
    good = chs.read_text()
    chs.write_text(good.replace("alpha: 10.0", "alpah: 10.0"))
    with pytest.raises(ConfigCompositionException, match="Key 'alpah' not in 'PlannerConfig'"):
        compose_conf(config_dir=conf)
    chs.write_text(good.replace("pop_batch: 64", "pop_batch: lots"))
    with pytest.raises(ConfigCompositionException, match="full_key: planner.pop_batch"):
        compose_conf(config_dir=conf)


def test_added_key_and_bad_ranges_are_caught_by_to_spec():
    # `+key=value` bypasses the schema on purpose; to_spec still refuses it.
    with pytest.raises(ValueError, match="unknown config key planner.gamma"):
        C.to_spec(compose_conf(["+planner.gamma=1"]), output_dir="o")
    for override, key in [("planner.eps=0.5", "planner.eps"), ("n_scenes=0", "n_scenes"),
                          ("batch_size=0", "batch_size"), ("devices=0", "devices"),
                          ("planner.occupied_threshold=1.5", "planner.occupied_threshold"),
                          ("backend.joint_speed=0", "backend.joint_speed"),
                          ("loop.plan_timeout_s=inf", "loop.plan_timeout_s")]:
        with pytest.raises(ValueError, match=f"config key {key}="):
            C.to_spec(compose_conf([override]), output_dir="o")


def test_output_dir_needs_a_hydra_job_or_an_argument():
    with pytest.raises(ValueError, match="output_dir.*outside a running Hydra job"):
        C.to_spec(compose_conf())
    assert C.to_spec(compose_conf(["output_dir=/data/run1"])).output_dir == "/data/run1"


@pytest.mark.parametrize("preset, n_scenes, params", [
    ("quickstart", 2, {"domain": "pipes,shelf", "planner": "chs,cmax"}),
    ("table1", 200, {"domain": "pipes,shelf", "planner": "chs,cmax,wunknown",
                     "predictor": "none"}),
])
def test_experiment_presets(preset, n_scenes, params):
    cfg = compose_conf([f"experiment={preset}"], return_hydra_config=True)
    assert cfg.n_scenes == n_scenes
    assert str(cfg.hydra.mode) == "RunMode.MULTIRUN"  # runs its sweep without -m
    assert OmegaConf.to_container(cfg.hydra.sweeper.params) == params
    assert OmegaConf.to_container(cfg.hydra.sweep, resolve=False)["dir"].startswith(
        f"multirun/{preset}/")
    assert cfg.hydra.job.chdir is False
    # A preset's value wins over config.yaml's, a command-line override wins over the preset's.
    assert compose_conf([f"experiment={preset}", "n_scenes=3"]).n_scenes == 3


def test_quickstart_runs_its_sweep_without_multirun_flag(tmp_path):
    """Run a stand-in task function through hydra.main with the real conf/ tree."""
    app = tmp_path / "app.py"
    app.write_text(textwrap.dedent("""
        import hydra
        from experiments.config import CONFIG_DIR, to_spec

        @hydra.main(config_path=str(CONFIG_DIR), config_name="config", version_base="1.3")
        def main(cfg):
            spec = to_spec(cfg)
            print("JOB", spec.domain.name, spec.planner.name, spec.n_scenes, spec.output_dir)

        main()
    """))
    sweep = tmp_path / "sweep"
    out = subprocess.run([sys.executable, str(app), "experiment=quickstart",
                          f"hydra.sweep.dir={sweep}"], cwd=tmp_path, capture_output=True,
                         text=True, timeout=120, check=False)
    assert out.returncode == 0, out.stderr
    jobs = sorted(line.split()[1:] for line in out.stdout.splitlines() if line.startswith("JOB"))
    assert jobs == [
        ["pipes", "chs", "2", str(sweep / "domain=pipes,planner=chs")],
        ["pipes", "cmax", "2", str(sweep / "domain=pipes,planner=cmax")],
        ["shelf", "chs", "2", str(sweep / "domain=shelf,planner=chs")],
        ["shelf", "cmax", "2", str(sweep / "domain=shelf,planner=cmax")],
    ]
    # Each job keeps its .hydra record (what makes a result reproducible).
    assert (sweep / "domain=pipes,planner=chs" / ".hydra" / "config.yaml").exists()


def test_resume_key_ignores_what_may_change_on_resume():
    a = C.to_spec(compose_conf(["n_scenes=4", "batch_size=2"]), output_dir="a")
    b = C.to_spec(compose_conf(["n_scenes=200", "batch_size=50", "devices=1"]), output_dir="b")
    c = C.to_spec(compose_conf(["planner.eps=3"]), output_dir="a")
    assert C.resume_key(a) == C.resume_key(b) != C.resume_key(c)
    assert C.resume_key(a)["planner"]["name"] == "chs" and "output_dir" not in C.resume_key(a)
