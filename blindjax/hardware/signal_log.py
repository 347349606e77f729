"""The raw-signal log of a trial: Parquet parts written as the samples arrive.

A Parquet file is readable only once its footer is written, so one growing file would lose
everything on a crash. The log is a directory of complete small files instead:
`samples-NNNNNN.parquet` (one per `flush_every` samples) and `events-NNNNNN.parquet` (one per
event), each written whole before the next sample is read; `read_log` concatenates them.

samples columns: call (int32, the execution's number), edge (int32), t (float64 s, the
controller's timestamp), q0..q5, qd0..qd5, tau0..tau5, r0..r5 (the residual).
events columns: call, t, kind (str), detail (str, JSON).
"""

from __future__ import annotations

import json
import pathlib

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

DOF = 6
SIGNALS = ("q", "qd", "tau", "r")


class SignalLog:
    """Appends samples and events under `directory` (created; must be empty or new)."""

    def __init__(self, directory, flush_every: int = 100):
        self.dir = pathlib.Path(directory)
        self.dir.mkdir(parents=True, exist_ok=True)
        if any(self.dir.glob("*.parquet")):
            raise FileExistsError(f"signal log directory {self.dir} already holds a log")
        self.flush_every = int(flush_every)
        self._rows: list[tuple] = []
        self._n_samples = self._n_events = 0

    def sample(self, call: int, edge: int, t: float, q, qd, tau, r):
        self._rows.append((call, edge, t, *np.asarray(q), *np.asarray(qd), *np.asarray(tau),
                           *np.asarray(r)))
        if len(self._rows) >= self.flush_every:
            self.flush()

    def event(self, call: int, t: float, kind: str, **detail):
        self.flush()  # samples before the event reach disk first
        table = pa.table({"call": pa.array([call], pa.int32()), "t": pa.array([t], pa.float64()),
                          "kind": [kind], "detail": [json.dumps(detail, default=_jsonable)]})
        pq.write_table(table, self.dir / f"events-{self._n_events:06d}.parquet")
        self._n_events += 1

    def flush(self):
        if not self._rows:
            return
        cols = list(zip(*self._rows))
        data = {"call": pa.array(cols[0], pa.int32()), "edge": pa.array(cols[1], pa.int32()),
                "t": pa.array(cols[2], pa.float64())}
        for k, name in enumerate(SIGNALS):
            for j in range(DOF):
                data[f"{name}{j}"] = pa.array(cols[3 + k * DOF + j], pa.float64())
        pq.write_table(pa.table(data), self.dir / f"samples-{self._n_samples:06d}.parquet")
        self._n_samples += 1
        self._rows.clear()

    def close(self):
        self.flush()


def _jsonable(x):
    return np.asarray(x).tolist()


def read_log(directory) -> tuple[dict, list[dict]]:
    """(samples, events): samples {call, edge, t: (N,), q, qd, tau, r: (N, 6)} in order;
    events [{call, t, kind, **detail}] in order. Raises FileNotFoundError naming the path."""
    d = pathlib.Path(directory)
    parts = sorted(d.glob("samples-*.parquet"))
    ev_parts = sorted(d.glob("events-*.parquet"))
    if not d.is_dir() or not (parts or ev_parts):
        raise FileNotFoundError(f"no signal log (samples-*.parquet / events-*.parquet) in {d}")
    samples = {"call": np.zeros(0, np.int32), "edge": np.zeros(0, np.int32), "t": np.zeros(0)}
    samples.update({k: np.zeros((0, DOF)) for k in SIGNALS})
    if parts:
        table = pa.concat_tables([pq.read_table(p) for p in parts])
        samples = {"call": table["call"].to_numpy(), "edge": table["edge"].to_numpy(),
                   "t": table["t"].to_numpy()}
        for name in SIGNALS:
            samples[name] = np.stack([table[f"{name}{j}"].to_numpy() for j in range(DOF)], -1)
    events = []
    for p in ev_parts:
        row = pq.read_table(p).to_pylist()[0]
        events.append({"call": row["call"], "t": row["t"], "kind": row["kind"],
                       **json.loads(row["detail"])})
    return samples, events


__all__ = ["SignalLog", "read_log"]
