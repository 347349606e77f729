"""`backend=replay log=PATH`: a logged rtde trial re-run offline.

Each call returns the next logged execution, recomputed from the raw signals alone: the
momentum observer (`ReplayConfig.observer_gain`/`observer_threshold`, on the arm carrying the
payload the trial declared (its log.json), restarted at each edge's first sample as online,
samples the client missed held as online) decides where the contact was detected from the
samples of the edges and the brake (the retract and the stop sequence are logged too, and
left out here), q_col is the
logged configuration there and the window ends at rest, so a different observer setting
can be tried on a real trial; the loop's `contact=` stage then re-runs the filter on it. The
planner must plan the same path as in the trial (same seed, same settings): a different one
is an error naming both.

    calls = replay_log(path, robot)      # [ReplayedCall], without the loop
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from blindjax.contracts import Execution, JointSignals, observed_execution
from blindjax.hardware.config import MAX_HELD_SAMPLES, ReplayConfig, observer_config
from blindjax.hardware.signal_log import read_log, read_manifest
from blindjax.robot.dynamics import arm_dynamics
from blindjax.robot.observer import observer_init, observer_step
from blindjax.robot.tool import Tool


@dataclasses.dataclass(frozen=True)
class ReplayedCall:
    """One logged execution re-run. path (L, 6); contact; failed_edge (-1 none); detect_index
    into the call's edge and brake samples (-1 none); q_col (6,); residual (N, 6) offline;
    logged_residual (N, 6) online; t, q, qd, tau (N,)/(N, 6) those raw samples; exec_s,
    path_length: over all of the call's samples (the retract included), as online."""

    path: np.ndarray
    contact: bool
    failed_edge: int
    detect_index: int
    q_col: np.ndarray
    residual: np.ndarray
    logged_residual: np.ndarray
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    edge: np.ndarray
    exec_s: float
    path_length: float


def replay_log(log, robot, config: ReplayConfig | None = None) -> list[ReplayedCall]:
    """Every call of the trial logged at `log`, re-run with `config`'s observer."""
    config = ReplayConfig(log=str(log)) if config is None else config
    samples, events = read_log(log)
    observer = observer_config(config)
    tool = Tool(**read_manifest(log)["trial"].get("tool") or {})
    dyn = arm_dynamics(robot, timestep=observer.dt, tool=tool)
    thr = np.asarray(observer.threshold)

    @jax.jit
    def scan(q, qd, tau):  # (T, 6) each -> residuals (T, 6), from rest state at q[0], qd[0]
        def body(state, x):
            state = observer_step(dyn, observer, state, *x)
            return state, state.residual

        return jax.lax.scan(body, observer_init(dyn, q[0], qd[0]), (q, qd, tau))[1]

    out = []
    for ev in (e for e in events if e["kind"] == "call"):
        call = ev["call"]
        path = np.asarray(ev["path"])
        every = samples["call"] == call
        mine = every & np.isin(samples["phase"], ("move", "brake"))
        t, q, qd, tau, edge = (samples[k][mine] for k in ("t", "q", "qd", "tau", "edge"))
        t_all, q_all = samples["t"][every], samples["q"][every]
        res = np.zeros_like(q)
        fired = np.zeros(len(t), bool)  # a sample fires if any of its held steps did (as online)
        for e in np.unique(edge):
            # as online: a gap of up to MAX_HELD_SAMPLES missed samples is held (each sample
            # repeated by its gap), a longer one restarts the observer
            idx = np.flatnonzero(edge == e)
            gap = np.ones(len(idx), np.int64)
            gap[1:] = np.maximum(np.round(np.diff(t[idx]) / observer.dt), 1)
            starts = np.flatnonzero(np.r_[True, gap[1:] - 1 > MAX_HELD_SAMPLES])
            for a, b in zip(starts, np.r_[starts[1:], len(idx)]):
                seg, reps = idx[a:b], gap[a:b].copy()
                reps[0] = 1
                held = [np.repeat(x[seg], reps, axis=0) for x in (q, qd, tau)]
                # padded to a power of two with the last sample (the scan is causal, so the
                # real rows are unchanged): one compilation per length bucket, not per segment
                # (a compilation per segment exhausted the JIT's memory on a 4-contact trial)
                n = len(held[0])
                pad = max(256, 1 << max(n - 1, 0).bit_length()) - n
                held = [jnp.asarray(np.concatenate([x, np.repeat(x[-1:], pad, axis=0)]), jnp.float32)
                        for x in held]
                r = np.asarray(scan(*held))[:n]
                res[seg] = r[np.cumsum(reps) - 1]
                over = np.any(np.abs(r) > thr, -1).astype(np.int8)
                fired[seg] = np.maximum.reduceat(over, np.cumsum(reps) - reps) > 0
        fired = np.flatnonzero(fired)
        detect = int(fired[0]) if len(fired) else -1
        contact = detect >= 0
        out.append(ReplayedCall(
            path=path, contact=contact, failed_edge=int(edge[detect]) if contact else -1,
            detect_index=detect, q_col=q[detect] if contact else path[-1], residual=res,
            logged_residual=samples["r"][mine], t=t, q=q, qd=qd, tau=tau, edge=edge,
            exec_s=float(t_all[-1] - t_all[0]) if len(t_all) else 0.0,
            path_length=float(np.sum(np.linalg.norm(np.diff(q_all, axis=0), axis=-1))) if len(t_all) else 0.0))
    return out


class ReplayBackend:
    """`backend=replay` (module docstring); B = 1 as the trial it replays."""

    name = "replay"
    records_signals = True
    iteration_overhead_s = 0.0

    def __init__(self, grid, robot, config: ReplayConfig | None = None):
        config = ReplayConfig() if config is None else config
        if not config.log:
            raise ValueError("backend=replay needs log=PATH, the directory of an rtde trial's signal log")
        self.grid, self.robot, self.config = grid, robot, config
        self.calls = replay_log(config.log, robot, config)
        self._next = 0

    def world_of(self, scenes):
        del scenes
        return None

    def __call__(self, paths, n_vertices, world, keys) -> Execution:
        del world, keys
        paths = np.asarray(paths)
        if paths.ndim != 3 or paths.shape[0] != 1:
            raise ValueError(f"backend=replay replays one scene: paths must be (1, L, 6), got {paths.shape}")
        if self._next >= len(self.calls):
            raise ValueError(f"the log {self.config.log} holds {len(self.calls)} executions; "
                             f"the loop asked for execution {self._next + 1}")
        rc = self.calls[self._next]
        n = int(np.asarray(n_vertices).reshape(-1)[0])
        planned = paths[0, :max(n, 1)]
        if planned.shape != rc.path.shape or not np.allclose(planned, rc.path, atol=1e-4):
            raise ValueError(f"execution {self._next + 1}: the planner's path {np.round(planned, 4).tolist()} "
                             f"is not the logged one {np.round(rc.path, 4).tolist()} (replay with the "
                             f"trial's seed and settings)")
        self._next += 1
        n_done = rc.failed_edge if rc.contact else len(rc.path) - 1
        if rc.contact:
            after = np.flatnonzero(np.arange(len(rc.t)) >= rc.detect_index)
            rest = after[np.max(np.abs(rc.qd[after]), -1) < 0.01]
            last = int(rest[0]) if len(rest) else len(rc.t) - 1
        else:
            last = len(rc.t) - 1
        lo = max(0, last + 1 - self.config.window)
        w = slice(lo, last + 1)
        signals = JointSignals.of_samples(rc.t[w], rc.q[w], rc.qd[w], rc.tau[w], rc.residual[w])
        q_end = rc.path[rc.failed_edge] if rc.contact else rc.path[-1]
        ex = observed_execution(
            self.grid, self.robot, rc.path, contact=rc.contact, n_done=n_done,
            failed_edge=rc.failed_edge, q_col=rc.q_col, q_end=q_end, exec_s=rc.exec_s,
            path_length=rc.path_length, signals=signals)
        return jax.tree.map(lambda x: jnp.asarray(x)[None], ex)


__all__ = ["ReplayBackend", "ReplayConfig", "ReplayedCall", "replay_log"]
