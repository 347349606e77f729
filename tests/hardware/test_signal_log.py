"""The signal log: samples and events in two Parquet datasets that pandas and pyarrow read
whole and correctly, written by a thread off the 500 Hz loop; read_log is their reader."""

import json

import numpy as np
import pyarrow.dataset as ds
import pyarrow.parquet as pq
import pytest

from blindjax.hardware.signal_log import SignalLog, read_log

RNG = np.random.default_rng(0)
N = 1200


def _fill(log):
    rows = []
    for i in range(N):
        q, qd, tau, r = RNG.normal(size=(4, 6))
        rows.append((1, i // 400, "move", 0.002 * i, q, qd, tau, r))
        log.sample(*rows[-1])
        if i % 10 == 0:
            log.event(1, 0.002 * i, "tick", i=i, q=q)
    return rows


@pytest.fixture
def written(tmp_path):
    log = SignalLog(tmp_path / "trial", meta={"host": "127.0.0.1"}, flush_s=0.05)
    rows = _fill(log)
    log.close()
    return tmp_path / "trial", rows


def test_pyarrow_reads_each_dataset_whole(written):
    # pq.read_table(directory) is what pandas.read_parquet(directory) calls (its pyarrow engine)
    path, rows = written
    samples = pq.read_table(path / "samples").to_pydict()
    assert len(samples["t"]) == N and list(samples)[:4] == ["call", "edge", "phase", "t"]
    np.testing.assert_array_equal(samples["t"], [r[3] for r in rows])
    np.testing.assert_array_equal(np.stack([samples[f"q{j}"] for j in range(6)], -1), [r[4] for r in rows])
    np.testing.assert_array_equal(np.stack([samples[f"tau{j}"] for j in range(6)], -1), [r[6] for r in rows])
    events = ds.dataset(path / "events").to_table().to_pylist()
    assert [e["kind"] for e in events] == ["tick"] * (N // 10)
    assert [json.loads(e["detail"])["i"] for e in events] == list(range(0, N, 10))
    # the documented reader gives the same, as arrays
    got, evs = read_log(path)
    np.testing.assert_array_equal(got["r"], [r[7] for r in rows])
    np.testing.assert_array_equal(got["edge"], [r[1] for r in rows])
    np.testing.assert_allclose(evs[3]["q"], rows[30][4])
    # the trial's directory itself is no dataset: reading it fails instead of mixing the two
    with pytest.raises(ValueError, match="log.json"):
        pq.read_table(path)
    with pytest.raises(ValueError, match="log.json"):
        ds.dataset(path).to_table()


def test_pandas_reads_each_dataset_whole(written):
    import pandas as pd  # a test dependency: the claim is checked, never skipped
    path, rows = written
    samples = pd.read_parquet(path / "samples")
    assert len(samples) == N and list(samples.columns[:4]) == ["call", "edge", "phase", "t"]
    np.testing.assert_array_equal(samples[[f"q{j}" for j in range(6)]], [r[4] for r in rows])
    assert len(pd.read_parquet(path / "events")) == N // 10
    with pytest.raises(ValueError, match="log.json"):
        pd.read_parquet(path)


def test_the_loop_only_buffers_and_flush_writes_everything_in_one_part(tmp_path):
    log = SignalLog(tmp_path / "trial", flush_s=3600.0)  # the writer thread stays asleep
    _fill(log)
    assert not list((tmp_path / "trial").rglob("*.parquet"))  # nothing written in the loop
    log.flush()  # what the backend does on a fault, a stop or an interrupt
    assert len(list((tmp_path / "trial" / "samples").glob("part-*.parquet"))) == 1
    assert len(list((tmp_path / "trial" / "events").glob("part-*.parquet"))) == 1
    assert len(read_log(tmp_path / "trial")[0]["t"]) == N
    log.close()
    with pytest.raises(FileNotFoundError, match="no signal log"):
        read_log(tmp_path)
