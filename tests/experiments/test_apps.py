"""gen_data and train as Hydra apps over run's config groups: the domain's presets and knobs
reach the training data, the data records them, and train refuses data of another
distribution. References: the library's own presets (`scenes.preset`) and dataclasses."""

import dataclasses
import json
import re
import subprocess
import sys

import pytest

from blindjax.training_data import DataConfig
from blindjax.world import scenes
from experiments import gen_data, train
from experiments.runner.app import compose, old_flags
from experiments.runner.config import SettingError


def test_gen_data_takes_a_domain_preset_and_knobs(tmp_path):
    run, data_cfg, domain_cfg, loop = gen_data.settings(compose("gen_data", [
        "domain=shelf", "domain.preset=v1", "domain.max_blockers=3", "n=32", "noise_rad=0.1",
        "loop.contact_mark=snapped", f"out={tmp_path}"]))
    assert domain_cfg == dataclasses.replace(scenes.preset("shelf", "v1"), max_blockers=3)
    assert data_cfg == DataConfig(noise_rad=0.1)
    # the partial maps follow the loop's own contact-mark setting, under the loop's own key
    assert (loop.contact_mark, loop.contact_mark_radius_m) == ("snapped", 0.03)
    assert run["domain"] == "shelf" and run["n"] == 32 and run["val"] == run["test"] == 64


@pytest.mark.parametrize("args, message", [
    (["n=0"], "config key n=0: must be >= 1"),
    (["edges=0"], "config key edges=0: must be >= 1"),
    (["loop.contact_mark=nearest"], "config key loop.contact_mark='nearest': must be one of"),
    (["domain.max_blockers=-1"], "config key domain.max_blockers=-1: must be >= 0"),
    (["domain.preset=nope"], "config key domain.preset='nope': must be one of paper, v1"),
])
def test_gen_data_refuses_bad_settings_naming_the_key(args, message):
    with pytest.raises(SettingError, match=message.replace("(", r"\(").replace(")", r"\)")):
        gen_data.settings(compose("gen_data", args))


def test_gen_data_refuses_to_mix_distributions_in_one_place(tmp_path):
    root = tmp_path / "pipes"
    root.mkdir()
    other = dataclasses.asdict(scenes.preset("pipes", "v1"))
    other["max_blockers"] = 7
    (root / "manifest.json").write_text(json.dumps(
        {"seed": 0, "data_config": dataclasses.asdict(DataConfig()), "domain_config": other}))
    run, data_cfg, domain_cfg, loop = gen_data.settings(compose("gen_data", [f"out={tmp_path}"]))
    with pytest.raises(SettingError, match="another domain_config"):
        gen_data.generate(run, data_cfg, domain_cfg, loop)
    assert not list(root.glob("*.npz"))
    # maps folded with another contact-mark rule are another distribution too
    (root / "manifest.json").write_text(json.dumps(
        {"seed": 0, "data_config": dataclasses.asdict(DataConfig()),
         "contact_mark": {"contact_mark": "point", "contact_mark_radius_m": 0.03}}))
    with pytest.raises(SettingError, match="another contact_mark"):
        gen_data.generate(run, data_cfg, domain_cfg, loop)


def _data_with(tmp_path, domain_config):
    root = tmp_path / "pipes"
    root.mkdir()
    (root / "manifest.json").write_text(json.dumps({"domain": "pipes",
                                                    "domain_config": domain_config}))
    return root


def test_train_uses_the_data_distribution_and_refuses_another(tmp_path):
    v1 = dataclasses.asdict(scenes.preset("pipes", "v1"))
    root = _data_with(tmp_path, v1)
    base = [f"data={tmp_path}", f"out={tmp_path}/o", f"results={tmp_path}/r"]
    assert train.data_domain(root, train.settings(compose("train", base))) == v1
    assert train.data_domain(root, train.settings(compose("train", base + ["domain.preset=v1"]))) == v1
    asked = train.settings(compose("train", base + ["domain.preset=v1", "domain.max_blockers=5"]))
    with pytest.raises(SettingError, match=r"max_blockers=2.*max_blockers=5"):
        train.data_domain(root, asked)


def test_train_without_data_says_how_to_make_it(tmp_path):
    run = train.settings(compose("train", [f"data={tmp_path}", f"out={tmp_path}/o",
                                           f"results={tmp_path}/r", "domain=shelf"]))
    with pytest.raises(SettingError, match=re.escape(
            f"experiments.gen_data domain=shelf out={tmp_path} (gen_data writes into its own run")):
        train.data_domain(tmp_path / "shelf", run)


def test_train_init_defaults_to_none_and_resolves_per_kind_and_domain(tmp_path):
    base = [f"data={tmp_path}", f"out={tmp_path}/o", f"results={tmp_path}/r"]
    assert train.settings(compose("train", base))["init"] is None
    # one setting for runs side by side (experiments/device/run.sh's EXTRA_TRAIN)
    run = train.settings(compose("train", base + [
        "init=results/checkpoints/${predictor.name}/${domain.name}", "predictor=diffusion",
        "domain=shelf"]))
    assert run["init"] == "results/checkpoints/diffusion/shelf"


def test_train_refuses_another_domain_and_untrained_kinds(tmp_path):
    root = _data_with(tmp_path, None)
    base = [f"data={tmp_path}", f"out={tmp_path}/o", f"results={tmp_path}/r"]
    with pytest.raises(SettingError, match="holds pipes data, not domain=shelf"):
        train.data_domain(root, dict(train.settings(compose("train", base)), domain="shelf"))
    with pytest.raises(SettingError, match="records no domain settings"):
        train.data_domain(root, train.settings(compose("train", base + ["domain.preset=v1"])))
    with pytest.raises(SettingError, match="a trained kind"):
        train.settings(compose("train", base + ["predictor=none"]))
    with pytest.raises(SettingError, match="select='iou': must be score or score_and_iou"):
        train.settings(compose("train", base + ["select=iou"]))


def test_the_command_lines_speak_hydra_and_say_user_errors_in_one_line(tmp_path):
    job = subprocess.run([sys.executable, "-m", "experiments.train", "predictor=diffusion",
                          "domain=shelf", "domain.preset=v1", "--cfg", "job"],
                         capture_output=True, text=True)
    assert job.returncode == 0, job.stderr
    assert "name: diffusion" in job.stdout and "name: shelf" in job.stdout
    assert "preset: v1" in job.stdout and "epochs: 40" in job.stdout
    bad = subprocess.run([sys.executable, "-m", "experiments.gen_data", "n=0", f"out={tmp_path}"],
                         capture_output=True, text=True)
    assert bad.returncode == 1 and bad.stderr.strip() == "error: config key n=0: must be >= 1"
    old = subprocess.run([sys.executable, "-m", "experiments.train", "widths=16,32"],
                         capture_output=True, text=True)
    assert old.returncode != 0 and "key=[value1,value2]" in old.stderr


def test_old_argparse_flags_are_refused_with_the_new_spelling():
    renamed = {"--set": "domain.{}", "--no-plan": "plan=false"}
    for args, new in [(["domain=pipes", "--scenes", "3"], "write scenes=3"),
                      (["--set", "clearance=0.02"], "write domain.clearance=0.02"),
                      (["--no-plan"], "write plan=false"), (["--contacts=50"], "write contacts=50")]:
        with pytest.raises(SystemExit, match=re.escape(new)):
            old_flags(args, "experiments.scene_stats", renamed)
    old_flags(["--cfg", "job", "-m", "domain=pipes,shelf", "scenes=3"], "x", renamed)  # Hydra's own
    job = subprocess.run([sys.executable, "-m", "experiments.contact_eval", "--domains", "pipes"],
                         capture_output=True, text=True)
    assert job.returncode == 1 and job.stderr.strip() == (
        "error: --domains is the old spelling: experiments.contact_eval is a Hydra app now; write "
        "domain=pipes (one per job; -m domain=pipes,shelf for both) (python -m "
        "experiments.contact_eval --help lists the keys)")
