"""The wall-time breakdown and the lane-utilization figure of merit (experiments.bench
breakdown), against counts worked out by hand and the trials the timed run wrote."""

import argparse
import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from experiments.benchmarks import breakdown as B


def test_lane_utilization_of_lock_step_batches_by_hand():
    # batch 1: 3 lanes for 3 iterations, 5 useful; batch 2: 2 lanes for 2, 4 useful
    got = B.lane_utilization([np.array([3, 1, 1]), np.array([2, 2])])
    assert got == {"useful_lane_iterations": 9, "lane_iterations": 13,
                   "lane_utilization": round(9 / 13, 4)}
    assert B.active_per_iteration(np.array([3, 1, 1])) == [3, 1, 1]
    assert B.active_per_iteration(np.array([0, 2, 4])) == [2, 2, 1, 1]


def test_from_trials_splits_batches_in_scene_order(tmp_path):
    job = tmp_path / "pipes-chs"
    job.mkdir()
    # stored out of order: scenes 0, 1 | 2, 3 | 4 are the batches of 2
    n_iters = {3: 1, 0: 4, 4: 2, 1: 1, 2: 3}
    rows = [{"scene_index": i, "num_iters": n, "domain": "pipes", "planner": "chs",
             "predictor": "none"} for i, n in n_iters.items()]
    pq.write_table(pa.Table.from_pylist(rows), job / "trials.parquet")
    (job / "config.yaml").write_text("batch_size: 2\n")
    got = B.from_trials([job])["jobs"][str(job)]
    assert got["job"] == "pipes/chs+none" and got["batch_size"] == 2
    assert got["active_per_iteration"] == [[2, 1, 1, 1], [2, 1, 1], [1, 1]]
    assert got["useful_lane_iterations"] == 11 and got["lane_iterations"] == 8 + 6 + 2
    figure = B.plot_active_lanes(B.from_trials([job]), tmp_path / "lanes.png")
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _job(root, name, n_iters, wall_s, device="NVIDIA H100 80GB HBM3", plan_s=1.0):
    job = root / name
    job.mkdir(parents=True)
    domain, planner = name.split("-")[:2]
    rows = [{"scene_index": i, "num_iters": n, "domain": domain, "planner": planner,
             "predictor": "none", "plan_s": plan_s} for i, n in enumerate(n_iters)]
    pq.write_table(pa.Table.from_pylist(rows), job / "trials.parquet")
    (job / "config.yaml").write_text(f"batch_size: {len(n_iters)}\n")
    (job / "compile.json").write_text(f'{{"device": "{device}", "wall_s": {wall_s}}}')
    return job


def test_the_table_record_names_the_device_and_every_jobs_wall(tmp_path, monkeypatch):
    monkeypatch.setattr(B, "OUT", tmp_path / "bench")
    jobs = [_job(tmp_path, "pipes-chs", [3, 1], 100.0), _job(tmp_path, "shelf-cmax", [2, 2], 50.5)]
    args = argparse.Namespace(from_trials=jobs, table_wall_s=120.0, parallel_jobs=2,
                                scenes=8)
    assert B.run(args) == 0
    got = json.loads((tmp_path / "bench" / "table1_nvidia-h100-80gb-hbm3.json").read_text())
    assert got["device"] == "NVIDIA H100 80GB HBM3" and got["n_jobs"] == 2
    assert got["table_wall_s"] == 120.0 and got["sum_of_job_walls_s"] == 150.5
    assert got["parallel_jobs"] == 2
    assert [j["wall_s"] for j in got["jobs"].values()] == [100.0, 50.5]
    assert got["lane_utilization"] == round((4 + 4) / (2 * 3 + 2 * 2), 4)


def test_jobs_run_again_alone_are_compared_by_wall_and_trial(tmp_path, monkeypatch):
    monkeypatch.setattr(B, "OUT", tmp_path / "bench")
    packed = [_job(tmp_path, "pipes-chs-p2", [3, 1], 100.0), _job(tmp_path, "shelf-cmax-p2", [2, 2], 80.0)]
    # alone: the same trials but the clock's columns (plan_s), and one trial that differs
    alone = [_job(tmp_path / "alone", "pipes-chs", [3, 1], 30.0, plan_s=0.2),
             _job(tmp_path / "alone", "shelf-cmax", [2, 5], 50.0)]
    args = argparse.Namespace(from_trials=packed, table_wall_s=100.0, parallel_jobs=2,
                              alone=alone, scenes=8)
    assert B.run(args) == 0
    got = json.loads((tmp_path / "bench" / "table1_nvidia-h100-80gb-hbm3.json").read_text())
    both = got["alone"]
    assert both["pipes/chs+none"]["differing_trials"] == 0
    assert both["pipes/chs+none"]["wall_s_alone"] == 30.0
    assert both["pipes/chs+none"]["wall_s_side_by_side"] == 100.0
    assert both["shelf/cmax+none"]["differing_trials"] == 1
    assert both["shelf/cmax+none"]["first_differing_scenes"] == [1]
    assert got["alone_mean_wall_s"] == 40.0 and got["job_by_job_estimate_s"] == 80.0
    assert got["speedup_estimate"] == 0.8


def test_jobs_alone_from_another_device_or_job_are_refused(tmp_path):
    packed = [_job(tmp_path, "pipes-chs-p2", [3, 1], 100.0)]
    table = B.table_record(B.from_trials(packed), packed, 100.0, 2)
    other_gpu = [_job(tmp_path / "a", "pipes-chs", [3, 1], 30.0, device="NVIDIA H200")]
    with pytest.raises(SystemExit, match="alone ran on NVIDIA H200"):
        B.alone_record(table, packed, other_gpu)
    other_job = [_job(tmp_path / "b", "shelf-chs", [3, 1], 30.0)]
    with pytest.raises(SystemExit, match="shelf/chs\\+none, which the table's jobs do not hold"):
        B.alone_record(table, packed, other_job)
    with pytest.raises(SystemExit, match="give --table-wall-s"):
        B.run(argparse.Namespace(from_trials=packed, table_wall_s=None, parallel_jobs=1,
                                 alone=other_job, scenes=8))


def test_a_table_of_jobs_from_two_devices_is_refused(tmp_path):
    jobs = [_job(tmp_path, "pipes-chs", [1], 1.0), _job(tmp_path, "shelf-chs", [1], 1.0, "cpu")]
    with pytest.raises(SystemExit, match="different devices"):
        B.table_record(B.from_trials(jobs), jobs, 2.0, 1)


def test_an_assembled_table_names_each_jobs_device(tmp_path, monkeypatch):
    monkeypatch.setattr(B, "OUT", tmp_path / "bench")
    jobs = [_job(tmp_path, "pipes-chs", [3, 1], 100.0),
            _job(tmp_path, "shelf-chs", [2, 2], 40.0, "NVIDIA H200"),
            _job(tmp_path, "shelf-cmax", [1, 1], 30.0, "NVIDIA H200")]
    args = argparse.Namespace(from_trials=jobs, table_wall_s=None, parallel_jobs=1,
                              provenance=True, scenes=8)
    assert B.run(args) == 0
    got = json.loads((tmp_path / "bench" / "table1_rows.json").read_text())
    assert got["devices"] == {"NVIDIA H100 80GB HBM3": ["pipes/chs+none"],
                              "NVIDIA H200": ["shelf/chs+none", "shelf/cmax+none"]}
    assert got["jobs"][str(jobs[1])]["last_process_wall_s"] == 40.0
    assert got["jobs"][str(jobs[1])]["weights_sha256"] is None  # no store_meta.json, no predictor
    # lanes: [3, 1] uses 4 of 6 lane-iterations, [2, 2] 4 of 4, [1, 1] 2 of 2
    assert got["lane_utilization"] == round(10 / 12, 4) and got["n_jobs"] == 3
    with pytest.raises(SystemExit, match="give one of them"):
        B.run(argparse.Namespace(from_trials=jobs, table_wall_s=5.0, parallel_jobs=1,
                                 provenance=True, scenes=8))


def test_a_job_dir_without_trials_is_named(tmp_path):
    with pytest.raises(SystemExit, match="holds no trials.parquet"):
        B.from_trials([tmp_path])


@pytest.mark.slow
def test_measured_iterations_agree_with_the_trials():
    args = argparse.Namespace(domain="pipes", planner="chs", predictor="none", scenes=2,
                              overrides=["loop.max_iters=3"])
    record = B.measure(args)
    rows = record["iterations"]
    assert [r["iteration"] for r in rows] == list(range(1, len(rows) + 1))
    assert rows[0]["active"] == 2 and all(r["host_s"] > -1e-3 for r in rows)
    assert record["lane_iterations"] == 2 * len(rows)
    assert record["useful_lane_iterations"] == sum(r["active"] for r in rows)
    assert all(0 < r["plan_lane_share"] <= 1 for r in rows if r["plan_lane_share"])
