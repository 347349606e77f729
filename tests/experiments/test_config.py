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

from blindjax.contact import OracleConfig
from blindjax.loop import LoopConfig
from blindjax.occupancy import NoPredictorConfig
from blindjax.planning.chs import CHSConfig
from blindjax.planning.search import SearchSettings
from blindjax.sim import GeometricConfig
from blindjax.world.scenes import PipesConfig, ShelfConfig, preset
from experiments.runner import config as C

GROUP_OPTIONS = {
    "domain": ["pipes", "shelf", "empty"],
    "planner": ["chs", "cmax", "wunknown", "freespace"],
    "predictor": ["none"],
    "backend": ["geometric"],
    "contact": ["oracle"],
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


def test_defaults_are_the_library_dataclasses_defaults():
    spec = C.to_spec(compose_conf(), output_dir="out")  # the quickstart preset is the default
    # ... which sets n_scenes, batch_size and the deterministic plan budget, nothing else
    quick = LoopConfig(search=SearchSettings(max_expansions=40000, capacity=2 ** 19))
    assert spec == C.RunSpec(
        seed=0, n_scenes=2, batch_size=2, devices=None, output_dir="out", domain="pipes",
        domain_config=PipesConfig(), loop=quick, planner=C.StageSpec("chs", CHSConfig()),
        backend=C.StageSpec("geometric", GeometricConfig()),
        contact=C.StageSpec("oracle", OracleConfig()),
        predictor=C.StageSpec("none", NoPredictorConfig()))
    with pytest.raises(dataclasses.FrozenInstanceError):
        spec.seed = 1


@pytest.mark.parametrize("group, option",
                         [(g, o) for g, opts in GROUP_OPTIONS.items() for o in opts])
def test_every_group_option_composes_to_plain_library_values(group, option):
    spec = C.to_spec(compose_conf([f"{group}={option}"]), output_dir="out")
    if group == "domain":
        assert spec.domain == option
        return
    section = getattr(spec, group).config
    assert getattr(spec, group).name == option
    # Plain values only: the library never sees OmegaConf or enums.
    for f in dataclasses.fields(section):
        assert type(getattr(section, f.name)) in (str, int, float, bool, type(None), tuple)


@pytest.mark.parametrize("section, cls", [
    ("loop", LoopConfig), ("planner", CHSConfig), ("backend", GeometricConfig),
    ("contact", OracleConfig)])
def test_every_setting_has_one_home(section, cls):
    """The composed config holds exactly the library dataclass's fields and defaults (the
    schema is derived from it; the yaml files restate no value)."""
    node = OmegaConf.to_container(compose_conf(["~experiment"])[section])
    node.pop("name", None)
    want = {f.name: f.default for f in dataclasses.fields(cls)
            if not dataclasses.is_dataclass(f.default)}
    if cls is LoopConfig:  # its search settings are loop. keys too
        want.update({C.SEARCH_KEYS.get(f.name, f.name): f.default
                     for f in dataclasses.fields(SearchSettings)})
    assert node == want


def test_domain_settings_come_from_the_library_or_a_preset():
    spec = C.to_spec(compose_conf(["domain=shelf"]), output_dir="o")
    assert spec.domain == "shelf" and spec.domain_config == ShelfConfig()
    v1 = C.to_spec(compose_conf(["domain.preset=v1"]), output_dir="o").domain_config
    assert v1 == preset("pipes", "v1")
    tight = C.to_spec(compose_conf(["domain.preset=v1", "domain.clearance=0.01"]),
                      output_dir="o").domain_config
    assert tight.clearance == 0.01 and tight.max_blockers == v1.max_blockers
    with pytest.raises(ValueError, match="config key domain.clearance=-0.01: must be >= 0"):
        C.to_spec(compose_conf(["domain.clearance=-0.01"]), output_dir="o")
    with pytest.raises(ValueError, match="v2"):
        C.to_spec(compose_conf(["domain.preset=v2"]), output_dir="o")


def test_no_two_classes_share_a_name():
    import importlib
    import inspect
    import pkgutil

    import blindjax

    seen = {}
    modules = [m.name for m in pkgutil.walk_packages(blindjax.__path__, "blindjax.")
               if "render" not in m.name] + ["experiments.runner.config", "experiments.run"]
    for name in modules:
        for cls_name, cls in inspect.getmembers(importlib.import_module(name), inspect.isclass):
            if cls.__module__ == name:
                assert cls_name not in seen, f"{cls_name} in {seen.get(cls_name)} and {name}"
                seen[cls_name] = name
    assert "LoopConfig" in seen and seen["LoopConfig"] == "blindjax.loop"


def test_overrides_are_typed():
    spec = C.to_spec(compose_conf(["loop.eps=3", "n_scenes=10", "loop.max_iters=5",
                                   "backend.joint_speed=0.5", "seed=7", "contact.noise_m=0",
                                   "planner.alpha=2", "loop.resolution=[0.1,0.1,0.1,0.2,0.3,0.3]"]),
                     output_dir="o")
    assert spec.loop.search.eps == 3.0 and type(spec.loop.search.eps) is float
    assert (spec.n_scenes, spec.loop.max_iters, spec.backend.config.joint_speed, spec.seed) == \
           (10, 5, 0.5, 7)
    assert spec.contact.config.noise_m == 0.0 and spec.planner.config.alpha == 2.0
    assert spec.loop.resolution == (0.1, 0.1, 0.1, 0.2, 0.3, 0.3)


@pytest.mark.parametrize("override, key", [
    ("planner.epz=3", "planner.epz"),
    ("planner.eps=3", "planner.eps"),  # the search's settings live in loop:
    ("loop.max_iter=3", "loop.max_iter"),
    ("n_scene=3", "n_scene"),
])
def test_typo_in_override_key_fails(override, key):
    with pytest.raises(ConfigCompositionException, match=f"Could not override '{key}'"):
        compose_conf([override])


@pytest.mark.parametrize("override, key, says", [
    ("loop.eps=abc", "loop.eps", "could not be converted to Float"),
    ("n_scenes=1.5", "n_scenes", "could not be converted to Integer"),
    ("loop.capacity=big", "loop.capacity", "could not be converted to Integer"),
    ("planner.alpha=lots", "planner.alpha", "could not be converted to Float"),
    ("domain.max_blockers=3.5", "domain.max_blockers", "could not be converted to Integer"),
])
def test_wrong_type_in_override_fails(override, key, says):
    with pytest.raises(ConfigCompositionException) as info:
        compose_conf([override])
    text = error_text(info.value)
    assert f"full_key: {key}" in text and says in text


def test_unknown_group_option_lists_the_choices():
    with pytest.raises(Exception, match=r"Could not find 'planner/astar'(.|\n)*cmax"):
        compose_conf(["planner=astar"])
    with pytest.raises(Exception, match=r"Could not find 'predictor/gpt'(.|\n)*cnn(.|\n)*none"):
        compose_conf(["predictor=gpt"])


@pytest.mark.parametrize("override, says", [
    ("planner.name=astar", "unknown planner 'astar'; registered: chs, cmax, freespace, wunknown"),
    ("domain.name=kitchen", "unknown scene domain 'kitchen'; valid domains: "),
    ("backend.name=mujoco", "unknown backend 'mujoco'; registered: geometric, mjx, replay, rtde"),
    ("contact.name=kalman", "unknown contact localizer 'kalman'; registered: cpf, oracle, posterior"),
    ("predictor.name=gpt", "unknown predictor 'gpt'; registered: cnn, diffusion, none"),
])
def test_an_unknown_stage_name_lists_the_registered_ones(override, says):
    with pytest.raises(ValueError, match=says.replace("(", r"\(")):
        C.to_spec(compose_conf([override]), output_dir="o")


def test_contact_posterior_composes_into_its_config():
    from blindjax.contact.posterior import FITTED_RESIDUAL_STD, PosteriorConfig

    spec = C.to_spec(compose_conf(["contact=posterior", "contact.radius_m=0.02"]), output_dir="o")
    assert spec.contact.name == "posterior"
    assert spec.contact.config == PosteriorConfig(radius_m=0.02)
    assert spec.contact.config.residual_std == FITTED_RESIDUAL_STD
    with pytest.raises(ValueError, match="contact.top_k"):
        C.to_spec(compose_conf(["contact=posterior", "contact.top_k=0"]), output_dir="o")


def test_typo_or_wrong_type_in_a_yaml_file_fails(tmp_path):
    conf = tmp_path / "conf"
    shutil.copytree(C.CONFIG_DIR, conf)
    chs = conf / "planner" / "chs.yaml"
    good = chs.read_text()
    chs.write_text(good + "alpah: 10.0\n")
    with pytest.raises(ConfigCompositionException, match="Key 'alpah' not in 'ChsSchema'"):
        compose_conf(config_dir=conf)
    chs.write_text(good + "count_near: lots\n")
    with pytest.raises(ConfigCompositionException, match="full_key: planner.count_near"):
        compose_conf(config_dir=conf)


def test_added_key_and_bad_ranges_are_caught_by_to_spec():
    # `+key=value` bypasses the schema on purpose; to_spec still refuses it.
    with pytest.raises(ValueError, match="unknown config key planner.gamma"):
        C.to_spec(compose_conf(["+planner.gamma=1"]), output_dir="o")
    for override, key in [("loop.eps=0.5", "loop.eps"), ("n_scenes=0", "n_scenes"),
                          ("batch_size=0", "batch_size"), ("devices=0", "devices"),
                          ("planner=wunknown planner.occupied_threshold=1.5",
                           "planner.occupied_threshold"),
                          ("planner.alpha=-1", "planner.alpha"),
                          ("backend.joint_speed=0", "backend.joint_speed"),
                          ("contact.noise_m=-0.1", "contact.noise_m"),
                          ("loop.resolution=[0.1,0.1]", "loop.resolution"),
                          ("loop.capacity=16", "loop.capacity"),
                          ("loop.plan_timeout_s=inf", "loop.plan_timeout_s")]:
        with pytest.raises(ValueError, match=f"config key {key}="):
            C.to_spec(compose_conf(override.split()), output_dir="o")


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
        from experiments.runner.config import CONFIG_DIR, to_spec

        @hydra.main(config_path=str(CONFIG_DIR), config_name="config", version_base="1.3")
        def main(cfg):
            spec = to_spec(cfg)
            print("JOB", spec.domain, spec.planner.name, spec.n_scenes, spec.output_dir)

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
    c = C.to_spec(compose_conf(["loop.eps=3"]), output_dir="a")
    assert C.resume_key(a) == C.resume_key(b) != C.resume_key(c)
    key = C.resume_key(a)
    assert key["planner"]["name"] == "chs" and "output_dir" not in key
    assert key["backend"] == {"name": "geometric", "config": dataclasses.asdict(GeometricConfig())}


def test_a_job_resumed_with_other_weights_is_refused(tmp_path):
    from blindjax.occupancy import checkpoint as ckpt
    from blindjax.occupancy.unet import UNetConfig
    from experiments.runner.store import TrialStore

    tiny = UNetConfig(widths=(2, 2, 2, 2), kernels=(3, 3, 3), n_points=1)
    weights = tmp_path / "cnn"

    def train(seed):  # what `experiments.train` leaves: a checkpoint under the same path
        ckpt.save_model(weights, "cnn", tiny, ckpt.build("cnn", tiny, seed=seed),
                        domain="pipes", shape=(24, 40, 32))

    train(0)
    spec = C.to_spec(compose_conf(["domain=pipes", "predictor=cnn",
                                   f"predictor.checkpoint={weights}"]), output_dir="a")
    key = C.resume_key(spec)
    assert key["predictor"]["weights_sha256"] == ckpt.weights_digest(weights)
    TrialStore(tmp_path / "job", meta=key)
    train(1)
    with pytest.raises(ValueError, match=r"other settings \(predictor.weights_sha256: '"):
        TrialStore(tmp_path / "job", meta=C.resume_key(spec))
    none = C.to_spec(compose_conf(["domain=pipes"]), output_dir="a")
    assert "weights_sha256" not in C.resume_key(none)["predictor"]


LOGGING_CHECK = """
import logging, logging.config
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
from experiments.runner.config import CONFIG_DIR
with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
    cfg = compose("config", return_hydra_config=True)
job = OmegaConf.to_container(cfg.hydra.job_logging, resolve=False)
job["handlers"] = {"console": job["handlers"]["console"]}  # not the run directory's log file
job["root"]["handlers"] = ["console"]
logging.config.dictConfig(job)
logging.getLogger("absl").info("orbax: Found 0 checkpoint steps")
logging.getLogger("jax._src.xla_bridge").info("Unable to initialize backend 'tpu'")
logging.getLogger("absl").warning("a real warning")
logging.getLogger("experiments.run").info("our own progress")
"""


def test_the_job_logging_keeps_library_info_out_and_our_own_in():
    proc = subprocess.run([sys.executable, "-c", LOGGING_CHECK], capture_output=True, text=True,
                          check=True, timeout=120)
    err = proc.stdout + proc.stderr  # Hydra's console handler writes to stdout
    assert "our own progress" in err and "a real warning" in err  # the check can fail
    assert "checkpoint steps" not in err and "tpu" not in err
