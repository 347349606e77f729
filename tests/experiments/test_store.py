"""TrialStore: resume after a kill, atomic files, dedupe, schema errors, older files."""

import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from experiments.runner.store import (
    ADDED_COLUMNS,
    FAILURES,
    LOOP_FAILURES,
    PARTS_DIR,
    SCHEMA,
    TRIALS_FILE,
    TrialStore,
    validate_rows,
)

ROOT = Path(__file__).resolve().parents[2]


def trial(i, **changes):
    row = {
        "success": i % 3 != 0, "num_iters": 1 + i % 5, "plan_s": 0.1 * i,
        "plan_wall_s": 0.25 * i, "exec_s": 10.0 + i,
        "pred_s": 0.0, "contact_s": 0.01 * i, "total_s": 10.0 + 1.11 * i, "num_contacts": i % 4,
        "num_marked": i % 3, "path_length": 1.0 + i, "expansions": 100 * i,
        "failure": "" if i % 3 != 0 else "max_iters", "scene_seed": 1000 + i, "scene_index": i,
        "domain": "pipes", "planner": "chs", "predictor": "none", "backend": "geometric",
        "batch_wall_s": 2.5, "n_devices": 1,
    }
    row.update(changes)
    return row


def indices(table):
    return table.column("scene_index").to_pylist()


def test_append_read_roundtrip(tmp_path):
    store = TrialStore(tmp_path)
    assert store.read().num_rows == 0 and store.done_indices() == set()
    assert store.variant() is None
    assert store.append([trial(2), trial(0), trial(1)]) == 3
    assert store.append([trial(3)]) == 1
    table = store.read()
    assert table.schema == SCHEMA
    assert indices(table) == [0, 1, 2, 3]
    assert store.done_indices() == {0, 1, 2, 3}
    assert table.to_pylist()[1] == trial(1)
    assert store.variant() == {"domain": "pipes", "planner": "chs", "predictor": "none",
                                   "backend": "geometric"}
    # trials.parquet is the consolidated table, readable on its own.
    assert indices(pq.read_table(tmp_path / TRIALS_FILE)) == [0, 1, 2, 3]
    assert len(list((tmp_path / PARTS_DIR).glob("part-*.parquet"))) == 2
    assert store.append([]) == 0


def test_reading_dedupes_repeated_scene_index(tmp_path):
    store = TrialStore(tmp_path)
    store.append([trial(0), trial(1)])
    # A part holding scene 1 again (e.g. written by an older run with another batch layout).
    pq.write_table(validate_rows([trial(1, num_iters=9), trial(2)]),
                   tmp_path / PARTS_DIR / "part-000001-000002-deadbeef.parquet")
    table = store.read()
    assert indices(table) == [0, 1, 2]
    assert store.consolidate().num_rows == 3
    assert indices(pq.read_table(tmp_path / TRIALS_FILE)) == [0, 1, 2]


def test_trials_parquet_alone_is_read(tmp_path):
    TrialStore(tmp_path / "job").append([trial(0), trial(1)])
    copy = tmp_path / "copy"
    copy.mkdir()
    os.replace(tmp_path / "job" / TRIALS_FILE, copy / TRIALS_FILE)
    assert TrialStore(copy).done_indices() == {0, 1}


def test_stray_tmp_files_are_ignored_and_removed(tmp_path):
    store = TrialStore(tmp_path)
    store.append([trial(0)])
    stray_part = tmp_path / PARTS_DIR / "part-000001-000001-00000000.parquet.tmp-999"
    stray_trials = tmp_path / f"{TRIALS_FILE}.tmp-999"
    stray_part.write_bytes(b"PAR1 half a file")
    stray_trials.write_bytes(b"PAR1 torn")
    assert store.done_indices() == {0}  # ignored by the reader
    store = TrialStore(tmp_path)  # a resumed job removes them
    assert not stray_part.exists() and not stray_trials.exists()
    store.append([trial(1)])
    assert indices(store.read()) == [0, 1]


_WRITER = textwrap.dedent("""
    import sys, time
    import pyarrow.parquet as pq
    import experiments.runner.store as store_mod
    sys.path.insert(0, {tests!r})
    from test_store import trial

    stage = sys.argv[2]
    real_write = pq.write_table
    calls = []

    def hanging_write(table, where, **kw):
        calls.append(str(where))
        is_part = "{parts}" in str(where)
        if (stage == "part" and is_part) or (stage == "consolidate" and not is_part):
            with open(where, "wb") as f:
                f.write(b"PAR1 partial")  # half a file under the temporary name
                f.flush()
            print("HANGING", flush=True)
            time.sleep(600)
        real_write(table, where, **kw)

    store_mod.pq.write_table = hanging_write
    s = store_mod.TrialStore(sys.argv[1])
    s.append([trial(0), trial(1)])
    s.append([trial(2), trial(3)])
""")


def _run_and_kill(tmp_path, root, stage):
    script = tmp_path / "writer.py"
    script.write_text(_WRITER.format(tests=os.path.dirname(__file__), parts=PARTS_DIR))
    proc = subprocess.Popen([sys.executable, str(script), str(root), stage],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert line.strip() == "HANGING", proc.stderr.read()
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)


@pytest.mark.parametrize("stage", ["part", "consolidate"])
def test_killed_mid_write_resumes_without_loss_or_duplicates(tmp_path, stage):
    root = tmp_path / "job"
    _run_and_kill(tmp_path, root, stage)  # killed while writing the first batch
    assert list(root.rglob("*.tmp-*")), "the kill should leave a temporary file behind"

    store = TrialStore(root)
    done = store.done_indices()
    # Killed while writing the part: the batch is not there. Killed while consolidating:
    # the part is complete and counts although trials.parquet was never written.
    assert done == (set() if stage == "part" else {0, 1})
    assert not list(root.rglob("*.tmp-*"))

    # Resume the way a runner does: skip what is done, append the rest batch by batch.
    for batch in ([0, 1], [2, 3], [4]):
        todo = [i for i in batch if i not in store.done_indices()]
        if todo:
            store.append([trial(i) for i in todo])
    table = store.read()
    assert indices(table) == [0, 1, 2, 3, 4]
    assert indices(pq.read_table(root / TRIALS_FILE)) == [0, 1, 2, 3, 4]
    assert table.to_pylist() == [trial(i) for i in range(5)]


def test_appending_a_stored_scene_raises(tmp_path):
    store = TrialStore(tmp_path)
    store.append([trial(0), trial(1)])
    with pytest.raises(ValueError, match="scene_index.*scene 1 is already stored"):
        store.append([trial(1), trial(2)])
    assert store.done_indices() == {0, 1}


def test_one_variant_per_store(tmp_path):
    store = TrialStore(tmp_path)
    store.append([trial(0)])
    with pytest.raises(ValueError, match="'planner'"):
        store.append([trial(1, planner="cmax")])
    with pytest.raises(ValueError, match="'domain'"):
        TrialStore(tmp_path / "other").append([trial(0), trial(1, domain="shelf")])


@pytest.mark.parametrize("changes, column", [
    ({"num_iters": 2.0}, "num_iters"),
    ({"num_iters": "3"}, "num_iters"),
    ({"num_iters": 2**31}, "num_iters"),
    ({"num_contacts": -1}, "num_contacts"),
    ({"success": 1}, "success"),
    ({"plan_s": "fast"}, "plan_s"),
    ({"plan_wall_s": -0.5}, "plan_wall_s"),
    ({"plan_wall_s": float("inf")}, "plan_wall_s"),
    ({"plan_wall_s": None}, "plan_wall_s"),
    ({"exec_s": float("nan")}, "exec_s"),
    ({"total_s": -1.0}, "total_s"),
    ({"expansions": True}, "expansions"),
    ({"domain": 3}, "domain"),
    ({"success": True, "failure": "no_path"}, "failure"),
    ({"success": False, "failure": ""}, "failure"),
    ({"success": False, "failure": "crashed"}, "failure"),
    ({"extra_column": 1}, "extra_column"),
])
def test_schema_violations_name_the_column(tmp_path, changes, column):
    store = TrialStore(tmp_path)
    with pytest.raises(ValueError, match=f"'{column}'"):
        store.append([trial(1), trial(2, **changes)])
    assert store.read().num_rows == 0  # nothing of the bad batch was written


def test_failure_kinds():
    # imported here: writer.py imports this module, and must stay free of JAX (its stdout is read)
    from blindjax.hardware.faults import HARDWARE_FAILURES

    assert LOOP_FAILURES == ("max_iters", "plan_timeout", "plan_capacity", "plan_budget",
                             "no_path", "error")
    assert FAILURES == LOOP_FAILURES + HARDWARE_FAILURES
    rows = [trial(0, failure="plan_capacity"), trial(3, failure="plan_timeout"),
            trial(4, success=False, failure="plan_budget"),
            trial(5, success=False, failure="hardware_protective_stop"),
            trial(6, success=False, failure="hardware_interrupted")]
    assert validate_rows(rows).column("failure").to_pylist() == [
        "plan_capacity", "plan_timeout", "plan_budget", "hardware_protective_stop",
        "hardware_interrupted"]
    with pytest.raises(ValueError, match="'failure' must be one of .*hardware_bogus"):
        validate_rows([trial(0, success=False, failure="hardware_bogus")])
    # the loop's labels are the store's
    from blindjax.loop import FAILURES as LOOP_LABELS
    assert set(LOOP_LABELS) == set(LOOP_FAILURES) | {""}


def test_plan_wall_s_follows_plan_s():
    assert SCHEMA.names[2:4] == ["plan_s", "plan_wall_s"]
    assert SCHEMA.field("plan_wall_s").type == pa.float64()


def test_missing_column_and_repeated_index(tmp_path):
    for column in ("pred_s", "plan_wall_s", "contact_s"):  # new rows need the added columns too
        row = trial(0)
        del row[column]
        with pytest.raises(ValueError, match=f"missing column '{column}'"):
            validate_rows([row])
    with pytest.raises(ValueError, match="'scene_index' repeats 4"):
        validate_rows([trial(4), trial(4)])


def test_numpy_scalars_and_tables_are_accepted(tmp_path):
    import numpy as np

    row = trial(5, success=np.bool_(True), failure="", num_iters=np.int32(4),
                plan_s=np.float32(0.5), scene_index=np.int64(5))
    store = TrialStore(tmp_path)
    store.append([row])
    store.append(pa.Table.from_pylist([trial(6)]))
    got = store.read().to_pylist()
    assert got[0]["num_iters"] == 4 and got[0]["plan_s"] == 0.5
    assert indices(store.read()) == [5, 6]


def test_meta_guards_resume_with_changed_settings(tmp_path):
    meta = {"seed": 0, "planner": {"name": "chs", "eps": 2.0}}
    TrialStore(tmp_path, meta=meta).append([trial(0)])
    assert TrialStore(tmp_path, meta=dict(meta)).done_indices() == {0}  # same settings
    changed = {"seed": 0, "planner": {"name": "chs", "eps": 3.0}}
    with pytest.raises(ValueError, match=r"planner\.eps: 2\.0 -> 3\.0"):
        TrialStore(tmp_path, meta=changed)
    assert TrialStore(tmp_path).done_indices() == {0}  # without meta: no check


def test_a_setting_the_trials_do_not_use_does_not_block_a_resume(tmp_path):
    meta = {"seed": 0, "planner": {"name": "chs", "config": {"beta": 1.0, "alpha": 10.0}}}
    TrialStore(tmp_path, meta=meta).append([trial(0)])
    now = {"seed": 0, "planner": {"name": "chs", "config": {"beta": 3.0, "alpha": 10.0}}}
    with pytest.raises(ValueError, match=r"planner\.config\.beta: 1\.0 -> 3\.0"):
        TrialStore(tmp_path, meta=now)
    unused = ["planner.config.beta", "not.in.the.meta"]
    assert TrialStore(tmp_path, meta=now, unused=unused).done_indices() == {0}
    other = {"seed": 0, "planner": {"name": "chs", "config": {"beta": 3.0, "alpha": 5.0}}}
    with pytest.raises(ValueError, match=r"planner\.config\.alpha: 10\.0 -> 5\.0"):
        TrialStore(tmp_path, meta=other, unused=unused)
    assert json.loads((tmp_path / "store_meta.json").read_text()) == meta  # kept as recorded


def test_the_committed_predictor_free_chs_job_resumes_under_todays_settings(tmp_path):
    """Its β (1, CHS's default then) is not read without a predictor; the default is 3 now."""
    import shutil

    from hydra import compose, initialize_config_dir

    from experiments.runner import config as C

    job = tmp_path / "pipes-chs"
    shutil.copytree(ROOT / "results/tables/table1_sweep/pipes-chs", job)
    with initialize_config_dir(config_dir=str(C.CONFIG_DIR), version_base=None):
        cfg = compose("config", overrides=["experiment=table1", "domain=pipes", "planner=chs"])
    spec = C.to_spec(cfg, output_dir=str(job))
    store = TrialStore(job, meta=C.resume_key(spec), unused=C.unused_settings("chs", "none"))
    assert len(store.done_indices()) == 200


OLD_SCHEMA = pa.schema([f for f in SCHEMA if f.name not in ADDED_COLUMNS])
"""The trial table before plan_wall_s, contact_s and num_marked (the committed results/tables
were written with it)."""


def old_rows(indices):
    rows = [trial(i) for i in indices]
    for r in rows:
        for column in ADDED_COLUMNS:
            del r[column]
    return pa.Table.from_pylist(rows, schema=OLD_SCHEMA)


def test_file_without_an_added_column_reads_it_as_null(tmp_path):
    assert ADDED_COLUMNS == ("plan_wall_s", "contact_s", "num_marked")
    pq.write_table(old_rows([1, 0]), tmp_path / TRIALS_FILE)
    table = TrialStore(tmp_path).read()
    assert table.schema == SCHEMA
    assert indices(table) == [0, 1]
    for column in ADDED_COLUMNS:
        assert table.column(column).to_pylist() == [None, None]
        assert np.isnan(table.column(column).to_numpy()).all()
    # every other column as written: scene 1 has plan_s 0.1 and exec_s 11.0
    assert table.column("plan_s").to_pylist() == [0.0, 0.1]
    assert table.column("exec_s").to_pylist() == [10.0, 11.0]
    assert table.column("failure").to_pylist() == ["max_iters", ""]


def test_old_parts_then_new_batches(tmp_path):
    parts = tmp_path / PARTS_DIR
    parts.mkdir()
    pq.write_table(old_rows([0, 1]), parts / "part-000000-000001-00000000.parquet")
    store = TrialStore(tmp_path)
    assert store.done_indices() == {0, 1}
    store.append([trial(2), trial(3)])
    table = store.read()
    assert indices(table) == [0, 1, 2, 3]
    assert table.column("plan_wall_s").to_pylist() == [None, None, 0.5, 0.75]
    consolidated = pq.read_table(tmp_path / TRIALS_FILE)
    assert consolidated.schema == SCHEMA
    assert consolidated.column("plan_wall_s").to_pylist() == [None, None, 0.5, 0.75]


@pytest.mark.parametrize("in_parts", [False, True])
def test_file_without_another_column_is_an_error(tmp_path, in_parts):
    part = tmp_path / PARTS_DIR / "part-000000-000000-00000000.parquet"
    path = part if in_parts else tmp_path / TRIALS_FILE
    path.parent.mkdir(exist_ok=True)
    pq.write_table(old_rows([0]).drop_columns(["exec_s"]), path)
    with pytest.raises(ValueError, match=f"{path.name}: missing column 'exec_s'"):
        TrialStore(tmp_path).read()


def test_differing_trials_ignore_only_the_clocks_columns():
    from experiments.runner.store import CLOCK_COLUMNS, differing_trials

    base = {"scene_index": 0, "num_iters": 3, "success": True, "exec_s": 87.9, "failure": ""}
    a = [base | {k: 1.0 for k in CLOCK_COLUMNS}, base | {"scene_index": 1}]
    b = [base | {k: 2.0 for k in CLOCK_COLUMNS}, base | {"scene_index": 1, "exec_s": 58.6},
         base | {"scene_index": 2}]
    # scene 1: a column of the trial itself (exec_s) differs; scene 2: in one table only
    assert differing_trials(a, b) == [1, 2]
    assert differing_trials(a, a[::-1]) == []
