"""blindjax as an installed package (issue 27): the wheel built from this checkout carries
conf/ and the shipped checkpoints, and, installed outside the checkout, runs a job, resolves
predictor=cnn, contact=cpf and scene=emulator_shelf_seed1 and loads what they need."""

import json
import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
import setuptools

from blindjax import resources

ROOT = Path(__file__).resolve().parents[1]
BUILD_INPUTS = ("pyproject.toml", "README.md", "blindjax", "experiments", "conf",
                "results/checkpoints")  # what the wheel is built from (pyproject.toml)
DATA_PACKAGES = {"blindjax._data.conf", "blindjax._data.checkpoints"}

LOAD_SHIPPED = """
import json
import blindjax, experiments
from hydra import compose, initialize_config_dir
from blindjax import resources, robot
from blindjax.stages import LOCALIZERS, PREDICTORS
from blindjax.contact import link_estimator
from blindjax.hardware.scene import SCENE_DIR, load_scene
from blindjax.world import scenes
from experiments.runner.config import CONFIG_DIR, to_spec

with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
    cfg = compose("config", overrides=["~experiment", "domain=shelf", "predictor=cnn",
                                       "contact=cpf", "scene=emulator_shelf_seed1"])
spec = to_spec(cfg, output_dir="unused")
shelf_cnn = PREDICTORS.make(spec.predictor.name, spec.domain, config=spec.predictor.config)
cpf = LOCALIZERS.make(spec.contact.name, scenes.get_domain(spec.domain).grid(), robot.ur10e(),
                      config=spec.contact.config)
scene = load_scene("emulator_shelf_seed1")
print(json.dumps({
    "modules": [blindjax.__file__, experiments.__file__],
    "data": [str(CONFIG_DIR), str(SCENE_DIR), str(resources.checkpoint_dir()),
             link_estimator.SHIPPED],
    "predictor": [type(shelf_cnn).__name__, shelf_cnn.meta["domain"]],
    "link_estimator": type(cpf.link_estimator).__name__,
    "scene": [scene.domain, spec.scene["domain"]],
}))
"""


def test_pyproject_lists_every_package():
    tomllib = pytest.importorskip("tomllib")
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
                 ["packages"])
    found = set(setuptools.find_packages(str(ROOT), include=["blindjax*", "experiments*"]))
    assert listed - DATA_PACKAGES == found


def test_a_checkout_reads_the_repository_data(monkeypatch):
    monkeypatch.delenv(resources.CONF_ENV, raising=False)
    monkeypatch.delenv(resources.CHECKPOINTS_ENV, raising=False)
    assert resources.conf_dir() == ROOT / "conf"
    assert resources.scene_dir() == ROOT / "conf" / "scene"
    assert resources.checkpoint_dir() == ROOT / "results" / "checkpoints"


def test_environment_variables_override_the_shipped_data(monkeypatch, tmp_path):
    monkeypatch.setenv(resources.CONF_ENV, str(tmp_path / "conf"))
    monkeypatch.setenv(resources.CHECKPOINTS_ENV, str(tmp_path / "ckpt"))
    assert resources.conf_dir() == tmp_path / "conf"
    assert resources.scene_dir() == tmp_path / "conf" / "scene"
    assert resources.checkpoint_dir() == tmp_path / "ckpt"


def test_a_missing_shipped_checkpoint_names_the_directory_and_the_variable(monkeypatch, tmp_path):
    from blindjax.occupancy import checkpoint as ckpt

    monkeypatch.setattr(ckpt, "SHIPPED", tmp_path)
    with pytest.raises(ckpt.CheckpointError,
                       match=re.escape(f"no shipped cnn checkpoint at {tmp_path}/cnn/shelf; "
                                       "set BLINDJAX_CHECKPOINTS")):
        ckpt.shipped_path("cnn", "shelf")


def _run(cmd, cwd, env, timeout):
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, f"{' '.join(map(str, cmd))} failed:\n{proc.stderr[-4000:]}"
    return proc.stdout


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    """The wheel built from a copy of the checkout's build inputs (so no build/ or egg-info
    lands in the checkout and no stale build output leaks in)."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    for name in BUILD_INPUTS:
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, src / name,
                            ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            (src / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, src / name)
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
          "--no-index", "-w", str(tmp / "dist"), str(src)], tmp, os.environ, 300)
    (whl,) = (tmp / "dist").glob("blindjax-*.whl")
    return whl


@pytest.mark.slow
def test_the_wheel_ships_conf_and_checkpoints_only(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    conf = {str(p.relative_to(ROOT / "conf")) for p in (ROOT / "conf").rglob("*.yaml")}
    ckpts = {str(p.relative_to(ROOT / "results" / "checkpoints"))
             for p in (ROOT / "results" / "checkpoints").rglob("*") if p.is_file()}
    assert {f"blindjax/_data/conf/{n}" for n in conf} <= names
    assert {f"blindjax/_data/checkpoints/{n}" for n in ckpts} <= names
    data = {n for n in names if n.startswith("blindjax/_data/")}
    assert len(data) == len(conf) + len(ckpts)  # no tables, figures or bench JSON
    # the four predictor checkpoints are ~4 MB each (orbax, float32, the default widths)
    assert wheel.stat().st_size < 20e6


@pytest.mark.slow
def test_the_installed_wheel_runs_a_job_and_loads_the_shipped_data(wheel, tmp_path):
    site, work = tmp_path / "site", tmp_path / "work"
    work.mkdir()
    _run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-index", "--target",
          str(site), str(wheel)], tmp_path, os.environ, 300)
    env = {k: v for k, v in os.environ.items() if not k.startswith("BLINDJAX_")}
    env["PYTHONPATH"] = str(site)  # the wheel, not the checkout (the dependencies: this venv)

    loaded = json.loads(_run([sys.executable, "-c", LOAD_SHIPPED], work, env, 600)
                        .strip().splitlines()[-1])
    for path in loaded["modules"] + loaded["data"]:
        assert Path(path).resolve().is_relative_to(site.resolve()), path
    assert loaded["predictor"] == ["CNNPredictor", "shelf"]
    assert loaded["link_estimator"] == "LinkEstimator"
    assert loaded["scene"] == ["shelf", "shelf"]

    # domain=empty: a shelf job first compiles the shelf generator (about 2 minutes on 2 cores)
    out = tmp_path / "job"
    _run([sys.executable, "-m", "experiments.run", "~experiment", "domain=empty", "n_scenes=1",
          "batch_size=1", "loop.max_iters=1", f"hydra.run.dir={out}"], work, env, 600)
    assert (out / "trials.parquet").is_file()
    sources = (out / ".hydra" / "hydra.yaml").read_text()
    assert f"path: {site / 'blindjax' / '_data' / 'conf'}" in sources  # the job's primary config
