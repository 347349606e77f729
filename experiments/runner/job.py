"""A job of the runner: its scenes (chosen once, remembered), its configured loop, its trials.

`Job` builds the loop of one `RunSpec` (`blindjax.compose.build_loop`) and runs its batches;
`run_job` runs or resumes a whole job into its trial store (`experiments.runner.store`) and
writes its compile record; `experiments.run` is the Hydra entry point around them.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import pathlib
import sys
import time

import jax
import numpy as np
from tqdm import tqdm

import blindjax.robot as robot_lib
from blindjax.compose import build_loop
from blindjax.errors import ConfigError
from blindjax.hardware import HardwareFault, PathRefused, RTDEConfig
from blindjax.hardware.scene import load_scene, scene_task
from blindjax.loop import Task, scene_mesh, task_of
from blindjax.planning import search
from blindjax.training_data import PAPER_LABEL, contact_mark_of
from blindjax.world import scenes as scene_lib
from experiments.runner.compiling import CompileLog, autotune_level
from experiments.runner.config import RunSpec, resume_key, unused_settings
from experiments.runner.scene_choice import SceneChoices
from experiments.runner.store import TrialStore

MAX_ATTEMPTS = 20  # candidate scenes tried per scene index before giving up
SOLVABLE_STEPS = 400  # search steps allowed to prove a scene solvable (deterministic budget)
HARDWARE_RECORD = "hardware.json"  # a real scene's job: the log's path, pre-flight and fault
COMPILE_RECORD = "compile.json"  # where the job's last run spent its compile time
FAULT_EXIT = 3


def scene_seed(seed: int, index: int, attempt: int) -> int:
    """A stable 31-bit seed for candidate `attempt` of scene `index` of a job."""
    h = hashlib.blake2b(f"{seed}/{index}/{attempt}".encode(), digest_size=4).digest()
    return int.from_bytes(h, "little") & 0x7FFFFFFF


def job_mesh(devices: int | None):
    """The scene mesh over the first `devices` local devices (None = all); None for one."""
    local = jax.local_devices()
    n = len(local) if devices is None else devices
    if n > len(local):
        raise ValueError(f"config key devices={devices}: only {len(local)} local "
                         f"{local[0].platform} device(s) here")
    return None if n == 1 else scene_mesh(local[:n])


def trained_elsewhere(meta: dict | None, domain_config, loop=None) -> dict[str, tuple]:
    """{setting: (trained on, this job)} where a predictor checkpoint's training data (its
    model.json's metrics: the scenes' domain_config, the loop's contact_mark rule its maps
    followed, its target label) differs from the job's domain settings, loop settings or the
    paper's label (what a checkpoint does not record is not compared)."""
    metrics = (meta or {}).get("metrics") or {}
    differ = {}
    trained = metrics.get("domain_config")
    if trained is not None and domain_config is not None:
        here = json.loads(json.dumps(dataclasses.asdict(domain_config)))
        differ.update({k: (trained.get(k), v) for k, v in here.items() if trained.get(k) != v})
    label = metrics.get("label")  # gen_data's label: not recorded before it had a choice
    if label is not None and label != PAPER_LABEL:
        differ["label"] = (label, PAPER_LABEL)
    marked = metrics.get("contact_mark")
    if marked is not None and loop is not None:
        for key, value in contact_mark_of(loop).items():
            if marked.get(key) != value:
                differ[f"loop.{key}"] = (marked.get(key), value)
    return differ


class Job:
    """The scenes, stages, jitted loop and solvability filter of one job."""

    def __init__(self, spec: RunSpec, mesh=...):
        """mesh: the scene mesh to split batches across; default from `spec.devices`."""
        self.spec = spec
        self.robot = robot_lib.ur10e()
        domain = scene_lib.get_domain(spec.domain)
        self.grid = domain.grid()
        offset, shape = domain.cabinet.unknown_offset, domain.cabinet.unknown_shape
        self.hardware_task = self.scene = None
        if spec.scene is not None:  # a real scene (backend=rtde / replay): one trial at a time
            # validated against the backend's own workspace and reach when it has them
            limits = spec.backend.config if isinstance(spec.backend.config, RTDEConfig) else None
            self.scene = load_scene(spec.scene, self.robot, limits)
            self.hardware_task, offset, shape = scene_task(self.scene, self.grid)
        self.mesh = job_mesh(spec.devices) if mesh is ... else mesh
        self.loop = build_loop(spec.domain, planner=spec.planner, backend=spec.backend,
                               contact=spec.contact, predictor=spec.predictor, loop=spec.loop,
                               robot=self.robot, region=(offset, shape), mesh=self.mesh)
        self.executor, predictor = self.loop.executor, self.loop.predictor
        differ = trained_elsewhere(getattr(predictor, "meta", None), spec.domain_config, spec.loop)
        if differ:  # a transfer experiment is legitimate, but it should never be a surprise
            print(f"warning: the {spec.predictor.name} checkpoint was trained on {spec.domain} "
                  "data with other settings (trained on -> this job): " + ", ".join(
                      f"{k}={a} -> {b}" for k, (a, b) in differ.items()), file=sys.stderr)
        self.choices = SceneChoices.for_spec(spec, SOLVABLE_STEPS)

    def _solvable(self, scenes) -> np.ndarray:
        """Does a path exist in G with full knowledge of the obstacles (deterministic budget)?

        Plans with the loop's own entry and edge cost, nothing learned yet (so it compiles once
        for both), and the true occupancy as the known one: every cost is then c_dist or inf.
        """
        task = task_of(scenes, full_knowledge=True)
        b = task.q_start.shape[0]
        task, _ = self.loop.place(task)
        belief = self.loop.init_belief(task)
        res = self.loop.plan(task, belief, max_steps=SOLVABLE_STEPS, timeout_s=1e6)
        return (np.asarray(res.status) == search.FOUND)[:b]

    def task(self, scenes) -> Task:
        return task_of(scenes)

    def scenes_for(self, indices: list[int]):
        """The solvable scene of each index: the first of its candidates (seed, index, attempt)
        that `_solvable` passes, looked up in `self.choices` first and recorded there.

        Every round checks len(indices) candidates (the pending indices' next attempts, padded),
        so the check compiles once, at the shape the loop's own plans have.
        """
        chosen = self.choices.lookup(indices)
        attempt = {i: 0 for i in indices if i not in chosen}
        width = len(indices)
        found, last = {}, None
        while attempt:
            per = max(1, width // len(attempt))  # attempts of each pending index this round
            cands = [(i, a) for i, a0 in attempt.items()
                     for a in range(a0, min(a0 + per, MAX_ATTEMPTS))]
            seeds = [scene_seed(self.spec.seed, i, a) for i, a in cands]
            padded = seeds + seeds[-1:] * (width - len(seeds))
            last = padded, scene_lib.sample_seeds(
                self.spec.domain, np.asarray(padded, np.uint32), self.spec.domain_config)
            ok = self._solvable(last[1])
            for (i, _a), seed, good in zip(cands, seeds, ok):
                if good and i not in found:  # candidates are in attempt order
                    found[i] = seed
            for i in list(attempt):
                if i in found:
                    del attempt[i]
                    continue
                attempt[i] += per
                if attempt[i] >= MAX_ATTEMPTS:
                    raise RuntimeError(
                        f"no solvable {self.spec.domain} scene for index {i} in "
                        f"{MAX_ATTEMPTS} candidates: the domain generator or lattice is off")
        self.choices.record(found)
        chosen.update(found)
        seeds = [chosen[i] for i in indices]
        if last is not None and last[0] == seeds:  # the usual case: every first candidate
            return seeds, last[1]
        return seeds, scene_lib.sample_seeds(self.spec.domain, np.asarray(seeds, np.uint32),
                                           self.spec.domain_config)

    def connect(self):
        """A real arm's backend: connect and run its pre-flight (before anything is planned)."""
        if self.scene is not None and hasattr(self.executor, "connect"):
            self.executor.connect(self.scene.tool)

    def hardware_record(self, error: BaseException | None = None) -> dict | None:
        """What `hardware.json` holds: the backend's summary and how the job ended."""
        if not hasattr(self.executor, "summary"):
            return None
        record = self.executor.summary()
        if error is not None:
            record["ended"] = {"error": type(error).__name__, "message": str(error),
                               "reason": getattr(error, "reason", None),
                               "stop": getattr(error, "stop", None),
                               "checks": getattr(error, "checks", None)}
        return record

    def run_hardware_trial(self, index: int, progress=None) -> tuple[list[dict], BaseException | None]:
        """One trial of the real scene: (its row, the fault or interrupt that ended it or
        None). A trial that ends on a fault is a result: its row holds failure=
        hardware_<reason>, the iterations, execution time and path length executed so far."""
        t0 = time.perf_counter()
        seeds = [scene_seed(self.spec.seed, index, 0)]
        planned = {"iterations": 0, "plan_s": 0.0}

        def count(it, stats):
            planned["iterations"], planned["plan_s"] = it + 1, planned["plan_s"] + stats["plan_s"]
            if progress is not None:
                progress(it, stats)

        try:
            m = self.loop.run(self.hardware_task, self.executor.world_of(None), np.asarray(seeds),
                              progress=count)
        except (HardwareFault, PathRefused, KeyboardInterrupt) as ended:
            if isinstance(ended, KeyboardInterrupt):
                self.executor.record_interrupt(ended)
            stats = getattr(self.executor, "stats", {})
            calls = stats.get("calls", 0) + 1  # the call that ended it
            m = {k: np.zeros(1) for k in ("plan_s", "plan_wall_s", "exec_s", "pred_s", "contact_s",
                                          "total_s", "path_length")}
            m.update(success=np.zeros(1, bool), num_contacts=np.asarray([stats.get("contacts", 0)]),
                     num_marked=np.zeros(1, np.int32), expansions=np.zeros(1, np.int64),
                     num_iters=np.asarray([max(planned["iterations"], calls - 1)]),
                     failure=np.asarray([f"hardware_{getattr(ended, 'reason', 'interrupted')}"]))
            m["plan_s"][:] = m["plan_wall_s"][:] = planned["plan_s"]
            m["exec_s"][:], m["path_length"][:] = stats.get("exec_s", 0.0), stats.get("path_length", 0.0)
            m["total_s"] = m["plan_s"] + m["exec_s"]
            return self._rows([index], seeds, m, time.perf_counter() - t0), ended
        return self._rows([index], seeds, m, time.perf_counter() - t0), None

    def run_batch(self, indices: list[int], progress=None) -> list[dict]:
        """The rows of sampled scenes `indices` (a real scene: `run_hardware_trial`)."""
        if self.hardware_task is not None:
            raise ValueError("scene= runs one trial at a time: Job.run_hardware_trial")
        t0 = time.perf_counter()
        seeds, scenes = self.scenes_for(indices)
        tqdm.write(f"{len(indices)} solvable scenes chosen in {time.perf_counter() - t0:.1f} s")
        predictor = self.loop.predictor
        truth = predictor.truth_of(scenes) if self.loop.needs_truth else None  # a bound's input
        m = self.loop.run(self.task(scenes), self.executor.world_of(scenes), np.asarray(seeds),
                          progress=progress, truth=truth)
        return self._rows(indices, seeds, m, time.perf_counter() - t0)

    def _rows(self, indices, seeds, m, wall) -> list[dict]:
        s = self.spec
        rows = []
        for j, i in enumerate(indices):
            rows.append(dict(
                success=bool(m["success"][j]), num_iters=int(m["num_iters"][j]),
                plan_s=float(m["plan_s"][j]), plan_wall_s=float(m["plan_wall_s"][j]),
                exec_s=float(m["exec_s"][j]), pred_s=float(m["pred_s"][j]),
                contact_s=float(m["contact_s"][j]), total_s=float(m["total_s"][j]),
                num_contacts=int(m["num_contacts"][j]), num_marked=int(m["num_marked"][j]),
                path_length=float(m["path_length"][j]),
                expansions=int(m["expansions"][j]), failure=str(m["failure"][j]),
                scene_seed=int(seeds[j]), scene_index=int(i), domain=s.domain,
                planner=s.planner.name, predictor=self.loop.predictor.name,
                backend=s.backend.name,
                batch_wall_s=wall, n_devices=1 if self.mesh is None else self.mesh.devices.size))
        return rows


def run_job(spec: RunSpec, progress: bool = True):
    """Run (or resume) one job; returns the job's full trial table. A real scene's trial that
    ended on a fault or interrupt is stored, then its exception raised. The job directory's
    compile.json says where this run's compile time went (`experiments.runner.compiling.CompileLog`)
    and how long it waited for its first plan (`first_plan_s`)."""
    store = TrialStore(spec.output_dir, meta=resume_key(spec),
                       unused=unused_settings(spec.planner.name, spec.predictor.name))
    done = store.done_indices()
    todo = [i for i in range(spec.n_scenes) if i not in done]
    if todo:
        with CompileLog() as log:
            try:
                _run_todo(spec, store, todo, progress, log)
            finally:
                _write_compile_record(spec, log, len(todo))
    table = store.read()
    ok = np.asarray(table.column("success").to_pylist(), bool)
    print(f"{spec.domain} {spec.planner.name}+{spec.predictor.name}: "
          f"{len(ok)} trials, success {ok.mean():.2f} -> {spec.output_dir}/trials.parquet")
    return table


def _run_todo(spec: RunSpec, store: TrialStore, todo: list[int], progress: bool,
              log: CompileLog):
    job = Job(spec)
    ended = None
    try:
        job.connect()
        _write_record(spec, job)
        label = f"{spec.domain}/{spec.planner.name}+{spec.predictor.name}"
        with tqdm(total=spec.n_scenes, initial=spec.n_scenes - len(todo), desc=label,
                  unit="scene", disable=not progress) as bar:
            shown = [0, 0]  # trials of this batch the bar counts, the batch's size

            def report(it, st):  # the bar counts a batch's trials as they end
                log.mark("first_plan_s")  # the first iteration's plan has returned
                grow = max(0, min(st["ended"], shown[1]) - shown[0])
                shown[0] += grow
                bar.set_postfix(iteration=it + 1, working=f"{shown[1] - shown[0]}/{shown[1]}",
                                plan_s=f"{st['plan_s']:.2f}", plan_failed=st["plan_failed"],
                                refresh=grow == 0)
                if grow:
                    bar.update(grow)
            batch_size = 1 if spec.scene is not None else spec.batch_size
            for k in range(0, len(todo), batch_size):
                batch = todo[k:k + batch_size]
                shown[:] = [0, len(batch)]
                if spec.scene is not None:
                    rows, ended = job.run_hardware_trial(batch[0], progress=report)
                else:
                    rows = job.run_batch(batch, progress=report)
                store.append(rows)
                bar.update(len(batch) - shown[0])
                if ended is not None:
                    raise ended
    except BaseException as err:
        ended = err
        raise
    finally:
        getattr(job.executor, "close", lambda: None)()  # a real arm's connection
        _write_record(spec, job, ended)


def _write_compile_record(spec: RunSpec, log: CompileLog, n_trials: int):
    device = jax.local_devices()[0]
    record = {"device": device.device_kind, "platform": device.platform,
              "jax": jax.__version__, "xla_gpu_autotune_level": autotune_level(),
              "trials_run": n_trials, "batch_size": spec.batch_size, **log.summary()}
    _write_json(pathlib.Path(spec.output_dir) / COMPILE_RECORD, record)


def _write_record(spec: RunSpec, job: Job, ended: BaseException | None = None):
    """The job directory's hardware.json (a real arm's backend only)."""
    record = job.hardware_record(ended)
    if record is None:
        return
    _write_json(pathlib.Path(spec.output_dir) / HARDWARE_RECORD, record)


def _write_json(path: pathlib.Path, record: dict):
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(record, indent=2, default=str) + "\n")
    os.replace(tmp, path)


BOUND_PREDICTORS = ("truth",)
"""Predictors that read the truth (bounds for diagnosis): `experiment=table1` runs them only
when the command line names them."""


def refuse_unnamed_bound(predictor: str, experiment: str | None, argv: list[str]) -> None:
    """ConfigError when `experiment=table1` would run a bound that no `predictor=` override of
    the command line names (a glob, an edited sweep or a preset cannot bring one in)."""
    if predictor not in BOUND_PREDICTORS or experiment != "table1":
        return
    for arg in argv:
        key, _, value = arg.partition("=")
        if key.lstrip("+~") == "predictor" and predictor in value.split(","):
            return
    raise ConfigError("predictor", predictor,
                      f"named on the command line (predictor={predictor}) to run in "
                      "experiment=table1: it reads the true occupancy, a bound for diagnosis, "
                      "not one of the paper's methods")


