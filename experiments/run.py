"""Hydra entry point: run one job (n_scenes scenes of one domain with one planner variant).

    python -m experiments.run                       # the quickstart preset (a small sweep)
    python -m experiments.run -m domain=pipes,shelf planner=chs,cmax,wunknown
    python -m experiments.run experiment=table1     # the paper's Table I, predictor-free rows

Each job writes trials.parquet in its output directory, one batch at a time; rerunning a job
(same output directory) skips the trials it already holds.
"""

from __future__ import annotations

import hashlib
import time
import traceback

import hydra
import jax
import numpy as np
from omegaconf import DictConfig
from tqdm import tqdm

import blindjax.robot as robot_lib
from blindjax.hardware.scene import load_scene, scene_task
from blindjax.loop import Loop, Task, scene_mesh, task_of
from blindjax.planning import search
from blindjax.stages import BACKENDS, LOCALIZERS, PLANNERS, PREDICTORS
from blindjax.world import scenes as scene_lib
from experiments.config import CONFIG_DIR, RunSpec, resume_key, to_spec
from experiments.store import TrialStore

MAX_ATTEMPTS = 20  # candidate scenes tried per scene index before giving up
SOLVABLE_STEPS = 400  # search steps allowed to prove a scene solvable (deterministic budget)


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


class Job:
    """The scenes, stages, jitted loop and solvability filter of one job."""

    def __init__(self, spec: RunSpec, mesh=...):
        """mesh: the scene mesh to split batches across; default from `spec.devices`."""
        self.spec = spec
        self.robot = robot_lib.ur10e()
        domain = scene_lib.get_domain(spec.domain)
        self.grid = domain.grid()
        offset, shape = domain.cabinet.unknown_offset, domain.cabinet.unknown_shape
        self.hardware_task = None
        if spec.scene is not None:  # a real scene (backend=rtde / replay): one trial at a time
            self.hardware_task, offset, shape = scene_task(load_scene(spec.scene), self.grid)
        self.mesh = job_mesh(spec.devices) if mesh is ... else mesh
        stage = lambda registry, s, *args: registry.make(s.name, *args, config=s.config)  # noqa: E731
        planner = stage(PLANNERS, spec.planner, self.grid, self.robot)
        self.executor = stage(BACKENDS, spec.backend, self.grid, self.robot)
        localizer = stage(LOCALIZERS, spec.contact, self.grid, self.robot)
        predictor = stage(PREDICTORS, spec.predictor, spec.domain)
        self.loop = Loop(self.grid, self.robot, spec.loop, offset, shape, planner=planner,
                         executor=self.executor, localizer=localizer, predictor=predictor,
                         mesh=self.mesh)

    def _solvable(self, scenes) -> np.ndarray:
        """Does a path exist in G with full knowledge of the obstacles (deterministic budget)?

        Plans with the loop's own entry and edge cost, nothing learned yet (so it compiles once
        for both), and the true occupancy as the known one: every cost is then c_dist or inf.
        """
        task = task_of(scenes, full_knowledge=True)
        b = task.q_start.shape[0]
        task, _ = self.loop.place(task)
        belief = self.loop.init_belief(task)
        res = self.loop.plan(task, belief, np.ones(belief.z.shape[0], bool),
                             max_steps=SOLVABLE_STEPS, timeout_s=1e6)
        return (np.asarray(res.status) == search.FOUND)[:b]

    def task(self, scenes) -> Task:
        return task_of(scenes)

    def scenes_for(self, indices: list[int]):
        """The solvable scene of each index: candidates (seed, index, attempt) in order."""
        chosen = {}
        attempt = {i: 0 for i in indices}
        pending = list(indices)
        while pending:
            seeds = [scene_seed(self.spec.seed, i, attempt[i]) for i in pending]
            batch = scene_lib.sample_seeds(self.spec.domain, np.asarray(seeds, np.uint32),
                                           self.spec.domain_config)
            ok = self._solvable(batch)
            still = []
            for j, i in enumerate(pending):
                if ok[j]:
                    chosen[i] = seeds[j]
                else:
                    attempt[i] += 1
                    if attempt[i] >= MAX_ATTEMPTS:
                        raise RuntimeError(
                            f"no solvable {self.spec.domain} scene for index {i} in "
                            f"{MAX_ATTEMPTS} candidates: the domain generator or lattice is off")
                    still.append(i)
            pending = still
        seeds = [chosen[i] for i in indices]
        return seeds, scene_lib.sample_seeds(self.spec.domain, np.asarray(seeds, np.uint32),
                                           self.spec.domain_config)

    def run_batch(self, indices: list[int], progress=None) -> list[dict]:
        t0 = time.perf_counter()
        if self.hardware_task is not None:
            if len(indices) != 1:
                raise ValueError("scene= runs one trial at a time: batch_size=1")
            seeds = [scene_seed(self.spec.seed, indices[0], 0)]
            m = self.loop.run(self.hardware_task, self.executor.world_of(None), np.asarray(seeds),
                              progress=progress)
        else:
            seeds, scenes = self.scenes_for(indices)
            tqdm.write(f"{len(indices)} solvable scenes chosen in {time.perf_counter() - t0:.1f} s")
            m = self.loop.run(self.task(scenes), self.executor.world_of(scenes), np.asarray(seeds),
                              progress=progress)
        wall = time.perf_counter() - t0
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
                planner=s.planner.name, predictor=s.predictor.name, backend=s.backend.name,
                batch_wall_s=wall, n_devices=1 if self.mesh is None else self.mesh.devices.size))
        return rows


def run_job(spec: RunSpec, progress: bool = True):
    """Run (or resume) one job; returns the job's full trial table."""
    store = TrialStore(spec.output_dir, meta=resume_key(spec))
    done = store.done_indices()
    todo = [i for i in range(spec.n_scenes) if i not in done]
    if todo:
        job = Job(spec)
        label = f"{spec.domain}/{spec.planner.name}+{spec.predictor.name}"
        with tqdm(total=spec.n_scenes, initial=spec.n_scenes - len(todo), desc=label,
                  unit="scene", disable=not progress) as bar:
            batch_size = 1 if spec.scene is not None else spec.batch_size
            for k in range(0, len(todo), batch_size):
                batch = todo[k:k + batch_size]
                store.append(job.run_batch(batch, progress=lambda it, st: bar.set_postfix(
                    iteration=it + 1, active=st["active"], plan_s=f"{st['plan_s']:.2f}",
                    plan_failed=st["plan_failed"])))
                bar.update(len(batch))
        getattr(job.executor, "close", lambda: None)()  # a real arm's connection
    table = store.read()
    ok = np.asarray(table.column("success").to_pylist(), bool)
    print(f"{spec.domain} {spec.planner.name}+{spec.predictor.name}: "
          f"{len(ok)} trials, success {ok.mean():.2f} -> {spec.output_dir}/trials.parquet")
    return table


@hydra.main(config_path=str(CONFIG_DIR), config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    try:
        run_job(to_spec(cfg))
    except Exception:
        # Hydra's multirun re-raises a job's error only after every other job has run: say it
        # now, so a long sweep does not hide a broken job for hours.
        traceback.print_exc()
        raise


if __name__ == "__main__":
    main()
