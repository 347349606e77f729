"""Bring your own domain: a third domain in one file outside blindjax
(`examples/storage_boxes.py`) goes from scenes to its Table I rows with a trained CNN by
configuration alone. References: the domain's own settings dataclass (the knob given on the
command line bounds every scene) and the files each step must leave for the next."""

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from blindjax.world import scenes
from blindjax.world.scenes import common
from examples.storage_boxes import StorageBoxesConfig
from experiments import gen_data, train
from experiments.runner.config import SettingError, load_domain

SOURCE = "examples.storage_boxes:DOMAIN"
ROOT = Path(__file__).resolve().parents[2]


def test_a_domain_is_loaded_by_its_import_path_and_bad_paths_are_named():
    assert load_domain(SOURCE) == "storage_boxes" == load_domain(SOURCE)  # idempotent
    with pytest.raises(SettingError, match="cannot load it: ModuleNotFoundError"):
        load_domain("examples.no_such_module:DOMAIN")
    with pytest.raises(SettingError, match="must be a Domain, not a type"):
        load_domain("examples.storage_boxes:StorageBoxesConfig")


@pytest.mark.slow
def test_own_domain_scenes_data_cnn_and_table_rows_by_configuration(tmp_path):
    name = load_domain(SOURCE)
    knob = ["domain.max_boxes=3"]
    sc = scenes.sample_seeds(name, np.arange(3, dtype=np.uint32), StorageBoxesConfig(max_boxes=3))
    boxes = (np.asarray(sc.label) == common.BOX_OBJECT) & np.asarray(sc.primitives.valid)
    assert (boxes.sum(1) <= 3).all() and (boxes.sum(1) >= 2).all()

    data = tmp_path / "data"
    manifest = gen_data.main([f"domain={SOURCE}", *knob, "n=4", "val=4", "test=4", "batch=4",
                              "shard=4", f"out={data}"])
    assert manifest["domain_config"] == dataclasses.asdict(StorageBoxesConfig(max_boxes=3))

    out, results = tmp_path / "ckpt", tmp_path / "results"
    assert train.main(["predictor=cnn", f"domain={SOURCE}", f"data={data}", "epochs=1",
                       "batch=4", "widths=[2,2,2,2]", "kernels=[3,3,3]", "n_points=1",
                       "test_limit=4", f"state={tmp_path / 'state'}", f"out={out}",
                       f"results={results}"]) == 0
    report = json.loads((results / "predictors" / "cnn_storage_boxes.json").read_text())
    assert report["domain_config"]["max_boxes"] == 3

    env = dict(os.environ, PYTHONPATH=str(ROOT))
    job = tmp_path / "job"
    run = subprocess.run(
        [sys.executable, "-m", "experiments.run", "~experiment", f"domain={SOURCE}", *knob,
         "planner=chs", "predictor=cnn", f"predictor.checkpoint={out / 'cnn' / name}",
         "n_scenes=1", "batch_size=1", "loop.max_iters=2", f"hydra.run.dir={job}"],
        cwd=ROOT, env=env, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-2000:]
    trials = pq.read_table(job / "trials.parquet").to_pandas()
    assert list(trials["domain"]) == [name] and list(trials["predictor"]) == ["cnn"]
    table = subprocess.run([sys.executable, "-m", "experiments.tables", str(job), "--out",
                            str(tmp_path / "table1")], cwd=ROOT, env=env, capture_output=True,
                           text=True)
    assert table.returncode == 0, table.stderr[-2000:]
    md = (tmp_path / "table1.md").read_text()
    row = next(line for line in md.splitlines() if line.startswith("| CHS + CNN"))
    assert "Storage boxes: Succ. Rate" in md and row.endswith("| 1 |")  # its own column group
