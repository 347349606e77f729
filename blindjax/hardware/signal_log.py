"""The raw-signal log of a trial: two Parquet datasets, written off the 500 Hz loop.

A trial's log directory holds::

    log.json                  what the log is: its layout, columns and the trial's settings
    samples/part-NNNNNN.parquet   every sample received, in order
    events/part-NNNNNN.parquet    every event (a motion sent, a detection, a stop, a fault)

Each dataset has one schema, so `pandas.read_parquet(log / "samples")` and
`pyarrow.dataset.dataset(log / "events")` read it whole and correctly; `read_log(log)` is the
documented reader (samples as arrays, events as dicts). The log directory itself is not a
dataset: `log.json` makes `pandas.read_parquet(log)` fail loudly instead of mixing the two.

The 500 Hz loop only appends to a buffer (`sample`, `event`); a writer thread writes each
dataset's buffer as one more part every `flush_s` (a Parquet file is readable only once its
footer is written, so parts keep what is on disk readable after a crash: a killed process
loses at most the last `flush_s` of samples). `flush()` writes everything buffered and waits;
the backend calls it on every fault, stop and interrupt, so those keep every sample received.

samples columns: call (int32, the execution's number), edge (int32; -1 outside an edge), phase
(str: start before the first moveJ, move, brake, retract, stop: the stop sequence after a fault
or interrupt, from the sample that showed it), t (float64 s, the controller's timestamp), q0..q5, qd0..qd5, tau0..tau5,
r0..r5 (the observer's residual).
events columns: call (int32), t (float64, the controller's timestamp), kind (str), detail
(str, JSON).
"""

from __future__ import annotations

import json
import pathlib
import threading

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

DOF = 6
SIGNALS = ("q", "qd", "tau", "r")
PHASES = ("start", "move", "brake", "retract", "stop")
SAMPLE_SCHEMA = pa.schema([("call", pa.int32()), ("edge", pa.int32()), ("phase", pa.string()),
                           ("t", pa.float64())] +
                          [(f"{s}{j}", pa.float64()) for s in SIGNALS for j in range(DOF)])
EVENT_SCHEMA = pa.schema([("call", pa.int32()), ("t", pa.float64()), ("kind", pa.string()),
                          ("detail", pa.string())])
MANIFEST = "log.json"
LAYOUT = {"samples": "samples/part-*.parquet", "events": "events/part-*.parquet",
          "sample_columns": SAMPLE_SCHEMA.names, "event_columns": EVENT_SCHEMA.names,
          "reader": "blindjax.hardware.read_log(path) -> (samples, events)"}


class _Dataset:
    """One dataset's buffer and its parts on disk."""

    def __init__(self, directory: pathlib.Path, schema: pa.Schema):
        self.dir, self.schema = directory, schema
        self.dir.mkdir(parents=True)
        self.rows: list[tuple] = []
        self.last_taken: tuple | None = None  # the last row handed to the writer
        self.parts = 0

    def take(self) -> list[tuple]:
        rows, self.rows = self.rows, []
        if rows:
            self.last_taken = rows[-1]
        return rows

    def write(self, rows: list[tuple]):
        if not rows:
            return
        cols = list(zip(*rows))
        table = pa.table([pa.array(c, f.type) for c, f in zip(cols, self.schema)], schema=self.schema)
        tmp = self.dir / f".part-{self.parts:06d}.tmp"  # hidden until whole
        pq.write_table(table, tmp)
        tmp.rename(self.dir / f"part-{self.parts:06d}.parquet")
        self.parts += 1


class SignalLog:
    """Appends samples and events under `directory` (new or empty); `meta` goes into log.json."""

    def __init__(self, directory, meta: dict | None = None, flush_s: float = 0.5):
        self.dir = pathlib.Path(directory)
        self.dir.mkdir(parents=True, exist_ok=True)
        if any(self.dir.iterdir()):
            raise FileExistsError(f"signal log directory {self.dir} is not empty")
        (self.dir / MANIFEST).write_text(json.dumps(dict(LAYOUT, trial=meta or {}), indent=2,
                                                    default=_jsonable) + "\n")
        self.samples = _Dataset(self.dir / "samples", SAMPLE_SCHEMA)
        self.events = _Dataset(self.dir / "events", EVENT_SCHEMA)
        self.flush_s = float(flush_s)
        self._lock = threading.Lock()  # guards the buffers
        self._write_lock = threading.Lock()  # one writer at a time, parts in order
        self._wake = threading.Event()
        self._closed = False
        self.error: BaseException | None = None
        self._writer = threading.Thread(target=self._write_loop, name="signal-log", daemon=True)
        self._writer.start()

    def sample(self, call: int, edge: int, phase: str, t: float, q, qd, tau, r):
        row = (call, edge, phase, t, *np.asarray(q, np.float64), *np.asarray(qd, np.float64),
               *np.asarray(tau, np.float64), *np.asarray(r, np.float64))
        with self._lock:
            self.samples.rows.append(row)

    def last_sample_t(self) -> float | None:
        """The timestamp of the last sample appended (None: none yet). One list append is
        all `sample` does to the buffer, so a signal cannot leave a row half in."""
        with self._lock:
            row = self.samples.rows[-1] if self.samples.rows else self.samples.last_taken
        return None if row is None else row[3]

    def event(self, call: int, t: float, kind: str, **detail):
        row = (call, float(t), kind, json.dumps(detail, default=_jsonable))
        with self._lock:
            self.events.rows.append(row)

    def flush(self):
        """Write everything buffered so far, now, in this thread."""
        with self._write_lock:
            with self._lock:
                samples, events = self.samples.take(), self.events.take()
            self.samples.write(samples)
            self.events.write(events)
        if self.error is not None:
            raise RuntimeError(f"the signal log's writer failed: {self.error}") from self.error

    def close(self):
        if self._closed:
            return
        self._closed = True
        self._wake.set()
        self._writer.join(timeout=10.0)
        self.flush()

    def _write_loop(self):
        while not self._closed:
            self._wake.wait(self.flush_s)
            try:
                self.flush()
            except BaseException as err:  # kept for the next flush() in the main thread
                self.error = err
                return


def _jsonable(x):
    return np.asarray(x).tolist()


def read_log(directory) -> tuple[dict, list[dict]]:
    """(samples, events): samples {call, edge, phase, t: (N,), q, qd, tau, r: (N, 6)} in order;
    events [{call, t, kind, **detail}] in order. Raises FileNotFoundError naming the path."""
    d = pathlib.Path(directory)
    if not (d / MANIFEST).is_file():
        raise FileNotFoundError(f"no signal log in {d} (no {MANIFEST}: not a trial's log directory)")
    samples = _read(d / "samples", SAMPLE_SCHEMA)
    out = {"call": samples["call"].to_numpy(), "edge": samples["edge"].to_numpy(),
           "phase": np.asarray(samples["phase"].to_pylist(), dtype=object),
           "t": samples["t"].to_numpy()}
    for name in SIGNALS:
        out[name] = np.stack([samples[f"{name}{j}"].to_numpy() for j in range(DOF)], -1) \
            if samples.num_rows else np.zeros((0, DOF))
    events = [{"call": row["call"], "t": row["t"], "kind": row["kind"], **json.loads(row["detail"])}
              for row in _read(d / "events", EVENT_SCHEMA).to_pylist()]
    return out, events


def read_manifest(directory) -> dict:
    """The log's log.json (its layout and the trial's settings)."""
    return json.loads((pathlib.Path(directory) / MANIFEST).read_text())


def _read(directory: pathlib.Path, schema: pa.Schema) -> pa.Table:
    parts = sorted(directory.glob("part-*.parquet"))
    if not parts:
        return schema.empty_table()
    return pa.concat_tables([pq.read_table(p, schema=schema) for p in parts])


__all__ = ["EVENT_SCHEMA", "PHASES", "SAMPLE_SCHEMA", "SignalLog", "read_log", "read_manifest"]
