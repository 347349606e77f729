"""How well contacts are localized, measured honestly: no ground truth in any estimator's input.

A Hydra app over the same `domain` group as `experiments.run` (conf/contact_eval.yaml), one
domain per job:

    python -m experiments.contact_eval [source=loop|uniform|mjx] [contacts=200] [domain=pipes]
        [domain.preset=v1 domain.max_blockers=4 ...] ['estimators=[cpf,posterior]']
        [particles=250] [seed=0] [batch=25] [out=DIR] ['variants=[none,all]'] [figure=true]
    python -m experiments.contact_eval -m domain=pipes,shelf contacts=50     # both domains

Every estimator variant (the particle filter, `contact=cpf`, and the exhaustive posterior,
`contact=posterior`; each with no refinement, each refinement alone, and all three) runs on the
same contacts. Reported per variant, overall and per true link: the fraction within 4 cm (the
paper's measure: 73 % on the real UR10e) and 2 cm, the median error and the fraction on the
true link. Beside them, for the posterior, its ceilings (`experiments.runner.contact_bounds`: told
the true link, with a perfect decision among its candidates; diagnostics that read the truth
on purpose, in the record's `bounds`). The residual noise model is stated in the record: the posterior's Σ is fitted on
the observer's free-motion residual (`contact.posterior.FITTED_RESIDUAL_STD`), the filter's is
the sensor noise it assumes (`CPFConfig.residual_std`). Writes
<out>/<source>[_<domain>]_<device>.json and a figure beside it (out: the job's run directory
unless given; `out=results/contact` ships it). The uniform source has no domain.

Sources of contacts, and what each estimator is given:
  loop     the contacts the plan–execute loop makes: sampled scenes of each domain, the loop's
           first CHS plan from the start executed on the geometric backend, each first contact
           kept (q_col, the motion into it, the true surface sample as the truth). The joint
           residual is synthesized for that contact (`contact.synthetic.observe`: a held force
           in the sample's friction cone, the observer's response, sensor noise, model-error
           bias). Known free: the execution's `free`, the loop's own `certified_free` over the
           completed edges.
  uniform  configurations uniform over the joint limits, the contact link uniform over 1..6
           (`contact.synthetic.synthetic_contacts`), approached along the contact's motion.
           The obstacle is a 2 cm sphere touching the contact sample on its outward side; the
           stopped edge began where the robot's voxel set was last clear of it (the geometric
           backend's rule) and a random fraction of a lattice step more, after three completed
           edges of 0.1 rad (an approach whose completed edges meet it is redrawn). Known free
           is `certified_free` of the completed edges: free space that cannot hold the contact
           because an obstacle is really there, not because a ball was cut around the answer.
  mjx      the registered `mjx` backend (on a GPU): straight and perturbed start-to-goal paths
           of sampled scenes, the executions that stopped at a true contact; known free: the
           execution's `free`.

Measured on a shared 2-core CPU (2026-12-23, compilation cache warm): the loop source at 36
scenes per domain, batch 6, 100 particles: 235 s pipes, 311 s shelf (the 12 variants
included); `source=uniform contacts=200 particles=100` 212 s. A cold first run compiles for
minutes more (2026-12-18: 50 min for 12 scenes per domain).
"""

from __future__ import annotations

import experiments.runner.fast_compile  # noqa: F401  (before JAX starts: blindjax's imports start it)

# isort: split
import dataclasses
import json
import time
from pathlib import Path

import hydra
import jax
import jax.numpy as jnp
import numpy as np
from omegaconf import DictConfig
from tqdm import tqdm

import blindjax.robot as robot_lib
from blindjax.compose import build_loop
from blindjax.contact import synthetic as synth
from blindjax.contact.cpf import CPFConfig, CPFLocalizer
from blindjax.contact.posterior import PosteriorConfig, PosteriorLocalizer
from blindjax.contracts import Execution, ExecutionTruth, JointSignals
from blindjax.loop import LoopConfig, task_of
from blindjax.planning.search import SearchSettings
from blindjax.sim import MjxBackend
from blindjax.world import VoxelGrid, certified_free, swept_margin
from blindjax.world import scenes as scene_lib
from experiments.runner.app import compose, launch, one_line_errors, value
from experiments.runner.bench_io import device_name, slug
from experiments.runner.config import CONFIG_DIR, SettingError, domain_config_of
from experiments.runner.contact_bounds import bound_errors, refinement_reach, summarize_bounds

OUT = Path("results/contact")
SOURCES = ("loop", "uniform", "mjx")
REFINEMENTS = ("admissible", "unexplored", "link_estimator")
VARIANTS = {"none": (), **{f"{r} only": (r,) for r in REFINEMENTS},
            "admissible+unexplored": REFINEMENTS[:2], "all": REFINEMENTS}
"""Variant name -> the refinements it switches on ("admissible+unexplored": all but the link
estimator, the posterior's default)."""
ESTIMATORS = ("cpf", "posterior")
SYNTHETIC_GRID = VoxelGrid.create((-1.5, -1.5, -1.2), (150, 150, 130), 0.02)
"""The arm's reach (1.3 m) around the base at the domains' 2 cm voxels."""
APPROACH_EDGES, APPROACH_RAD = 3, 0.1
BACK_RAD = (0.0, 0.1)
"""How much further back than the first meeting the stopped edge began (rad): a fraction of
the loop's lattice steps (0.02-0.3 rad)."""
OBSTACLE_M = 0.02
LOOP_SEARCH = SearchSettings(pop_batch=64, capacity=2 ** 17, max_expansions=40_000)
"""The loop source's first plans: a deterministic budget, so the contacts are the same on any
machine (a plan that spends it is skipped: no execution, no contact)."""


def variant_config(base, refinements):
    return dataclasses.replace(base, **{r: r in refinements for r in REFINEMENTS})


def executions(robot, data: synth.SyntheticContacts, q_end, free, point=None,
               link=None) -> Execution:
    """`Execution` records (B leading) of contacts with synthesized residuals: the window as
    the signals, q and q̇ held over it, `free` the known free space, the truth from `data`
    (or point / link where given)."""
    b, w = data.residual.shape[:2]
    signals = JointSignals(t=jnp.broadcast_to(jnp.arange(w, dtype=jnp.float32) * 0.002, (b, w)),
                           q=jnp.repeat(data.q[:, None], w, 1), qd=jnp.repeat(data.qd[:, None], w, 1),
                           tau=jnp.zeros_like(data.residual), residual=data.residual)
    truth_link = data.link if link is None else link
    return Execution(
        reached=jnp.zeros(b, bool), contact=jnp.ones(b, bool), n_done=jnp.zeros(b, jnp.int32),
        failed_edge=jnp.zeros(b, jnp.int32), q_col=data.q, q_end=jnp.asarray(q_end, jnp.float32),
        exec_s=jnp.zeros(b), path_length=jnp.zeros(b), free=jnp.asarray(free, bool),
        signals=signals,
        truth=ExecutionTruth(contact_point=data.point if point is None else point,
                             contact_link=truth_link, first_link=truth_link,
                             detection_delay_s=jnp.full(b, -1.0, jnp.float32)))


# ---------------------------------------------------------------------------------------------
# Uniform links, approached through free space an obstacle leaves


def approach_path(q, qd, back) -> np.ndarray:
    """(APPROACH_EDGES + 2, 6): completed edges ending `back` rad before q along the motion,
    then the stopped edge through q."""
    u = qd / np.linalg.norm(qd)
    q_end = q - back * u
    steps = np.arange(APPROACH_EDGES, -1, -1) * APPROACH_RAD
    return np.concatenate([q_end - steps[:, None] * u, (q_end + APPROACH_RAD * u)[None]])


def _obstacle_voxels(grid: VoxelGrid, point, normal) -> np.ndarray:
    """(K, 3) centres of the voxels of the OBSTACLE_M sphere touching `point` on its outward
    side (the world's rasterization: centre within the radius plus half a voxel)."""
    centre = point + OBSTACLE_M * normal
    h = grid.voxel_size
    lo = np.floor((centre - OBSTACLE_M - h - np.asarray(grid.origin)) / h).astype(int)
    idx = lo + np.stack(np.meshgrid(*[np.arange(int(2 * (OBSTACLE_M + h) / h) + 2)] * 3,
                                    indexing="ij"), -1).reshape(-1, 3)
    occ = np.asarray(grid.origin) + (idx + 0.5) * h
    return occ[np.linalg.norm(occ - centre, axis=-1) <= OBSTACLE_M + h / 2]


def meets(grid: VoxelGrid, robot, qs, occ) -> np.ndarray:
    """(N,) bool: the robot's voxel set at each configuration qs (N, 6) meets a voxel of `occ`
    (the world's rule: |g - o| <= r + |c - g| + m, g the voxel of a sphere's centre c, o an
    occupied voxel's centre, m the swept margin)."""
    spheres = np.asarray(_spheres(robot, jnp.asarray(qs, jnp.float32)))  # (N, S, 4)
    h = grid.voxel_size
    g = np.floor((spheres[..., :3] - np.asarray(grid.origin)) / h)
    gc = np.asarray(grid.origin) + (g + 0.5) * h
    reach = spheres[..., 3] + np.linalg.norm(spheres[..., :3] - gc, axis=-1) + swept_margin(grid)
    d = np.min(np.linalg.norm(gc[..., None, :] - occ, axis=-1), axis=-1)
    return np.any(d <= reach + 1e-9, axis=-1)


def stopped_edge_start(grid: VoxelGrid, robot, q, qd, point, normal, rng):
    """How far back along the motion (rad) the stopped edge began, or None: the robot's voxel
    set first meets the obstacle some b before q (the geometric backend would have stopped
    there); the edge began a lattice step's random fraction before that, and the completed
    edges before it must not meet the obstacle (else this approach is redrawn)."""
    occ = _obstacle_voxels(grid, point, normal)
    u = qd / np.linalg.norm(qd)
    backs = np.arange(0.0, 0.5, 0.01)
    hit = meets(grid, robot, q[None] - backs[:, None] * u, occ)
    clear = np.flatnonzero(~hit)
    if not len(clear):
        return None
    back = backs[clear[0]] + rng.uniform(*BACK_RAD)
    path = approach_path(q, qd, back)
    t = np.linspace(0.0, 1.0, 9)[:, None]
    done = np.concatenate([(1 - t) * a + t * b for a, b in zip(path[:-2], path[1:-1])])
    return None if meets(grid, robot, done, occ).any() else back


_spheres = jax.jit(robot_lib.link_spheres)


def uniform_batches(robot, n: int, seed: int, batch: int):
    """(grid, [Execution]) for n uniform-link contacts in batches (seeds apart from training's)."""
    grid = SYNTHETIC_GRID
    rng = np.random.default_rng(seed)
    free_fn = jax.jit(lambda path: certified_free(grid, robot, path, APPROACH_EDGES))
    out, drawn, kept = [], 0, []
    with tqdm(total=n, desc="uniform contacts", unit="contact") as bar:
        while len(kept) < n:
            data = synth.synthetic_contacts(robot, batch, 1_000_003 + seed * 7919 + drawn)
            drawn += 1
            for i in range(batch):
                q, qd = np.asarray(data.q[i], np.float64), np.asarray(data.qd[i], np.float64)
                back = stopped_edge_start(grid, robot, q, qd, np.asarray(data.point[i], np.float64),
                                          np.asarray(data.normal[i], np.float64), rng)
                if back is None:
                    continue
                path = approach_path(q, qd, back)
                kept.append((jax.tree.map(lambda x, i=i: x[i], data), path[-2],
                             free_fn(jnp.asarray(path, jnp.float32))))
                bar.update(1)
                if len(kept) == n:
                    break
    for k in range(0, n, batch):
        part = kept[k:k + batch]
        data = jax.tree.map(lambda *x: jnp.stack(x), *[p[0] for p in part])
        out.append((grid, executions(robot, data, np.stack([p[1] for p in part]),
                                     jnp.stack([p[2] for p in part]))))
    return grid, out, drawn * batch


# ---------------------------------------------------------------------------------------------
# The loop's own contacts


def loop_batches(robot, n_scenes: int, seed: int, batch: int, domains, configs=None):
    """{domain: (grid, [Execution with a synthesized residual])}: the first contact of the
    loop's first CHS plan in each of n_scenes sampled scenes (those whose plan ran into one).
    configs: {domain: its settings} (a domain not named: its defaults)."""
    out = {}
    for d in domains:
        dom = scene_lib.get_domain(d)
        grid, cfg = dom.grid(), (configs or {}).get(d)
        loop = build_loop(d, loop=LoopConfig(search=LOOP_SEARCH), robot=robot)
        executor = loop.executor
        surface = jax.jit(lambda q: robot_lib.surface_points(robot, q)[0])
        groups = []
        for k in tqdm(range(0, n_scenes, batch), desc=f"{d} loop contacts", unit="batch"):
            seeds = np.arange(k, min(n_scenes, k + batch), dtype=np.uint32) + 100_000 * seed
            scenes = scene_lib.sample_seeds(d, seeds, cfg)
            task = task_of(scenes)
            belief = loop.init_belief(task)
            res = loop.plan(task, belief)
            paths, n_vert = loop.paths(task, belief, res)
            found = np.asarray(res.status) == 1  # search.FOUND
            keys = jax.random.split(jax.random.key(int(seeds[0])), len(seeds))
            ex = executor(paths, jnp.where(jnp.asarray(found), n_vert, 1), executor.world_of(scenes),
                          keys)
            hit = np.flatnonzero(np.asarray(ex.contact) & found)
            if not len(hit):
                continue
            q_col = np.asarray(ex.q_col)[hit]
            q_end = np.asarray(ex.q_end)[hit]
            point = np.asarray(ex.truth.contact_point)[hit]
            sample = np.array([np.argmin(np.linalg.norm(np.asarray(surface(jnp.asarray(q))) - p,
                                                        axis=-1)) for q, p in zip(q_col, point)])
            back = q_col - q_end
            qd = 0.3 * back / np.maximum(np.linalg.norm(back, axis=-1, keepdims=True), 1e-9)
            data, kept = synth.observe(robot, q_col, sample, qd, seed=int(seeds[0]))
            idx = hit[kept]
            groups.append((grid, executions(robot, data, q_end[kept],
                                            np.asarray(ex.free)[idx])))
        out[d] = groups
    return out


# ---------------------------------------------------------------------------------------------
# MJX contacts through the Executor protocol (on a GPU)


def equal_groups(n: int, batch: int) -> tuple[int, int]:
    """(groups, size): the fewest groups of at most `batch` contacts, all of one size, that hold
    at least n contacts."""
    if n < 1 or batch < 1:
        raise ValueError(f"contacts ({n}) and batch ({batch}) must be at least 1")
    groups = -(-n // batch)
    return groups, -(-n // groups)


def mjx_batches(robot, n: int, seed: int, batch: int, domains, path_len: int = 8,
                configs=None):
    """{domain: [(grid, Execution with contact)]} until each domain holds at least n contacts.

    Paths: the straight start-to-goal motion (scenes are blocked: it meets an obstacle) and,
    after the first round, the same with its inner vertices perturbed by N(0, 0.15²) rad,
    so that contacts fall on different links and points. A domain's contacts come back in
    ceil(n / batch) groups of one size (n rounded up to a multiple of the group count), so that
    each estimator compiles once per domain: a rollout's hit count varies, and an estimator
    compiled per group size spent most of a GPU call compiling.
    """
    groups_per_domain, size = equal_groups(n, batch)
    want = groups_per_domain * size
    grids = {d: scene_lib.get_domain(d).grid() for d in domains}
    hits = {d: [] for d in domains}
    held, round_ = dict.fromkeys(domains, 0), 0
    rng = np.random.default_rng(seed)
    backends = {}
    with tqdm(total=want * len(domains), desc="mjx contacts", unit="contact") as bar:
        while min(held.values()) < want:
            for d in domains:
                if held[d] >= want:
                    continue
                if d not in backends:
                    backends[d] = MjxBackend(grids[d], robot)
                executor = backends[d]
                seeds = rng.integers(0, 2 ** 31 - 1, batch).astype(np.uint32)
                scenes = scene_lib.sample_seeds(d, seeds, (configs or {}).get(d))
                task = task_of(scenes)
                s = np.linspace(0.0, 1.0, path_len)[None, :, None]
                q0, q1 = np.asarray(task.q_start)[:, None], np.asarray(task.q_goal)[:, None]
                paths = q0 + s * (q1 - q0)
                if round_ > 0:
                    paths[:, 1:-1] += rng.normal(0.0, 0.15, paths[:, 1:-1].shape)
                paths = np.clip(paths, np.asarray(robot.q_min), np.asarray(robot.q_max))
                keys = jax.random.split(jax.random.key(int(seeds[0])), batch)
                ex = executor(jnp.asarray(paths, jnp.float32),
                              jnp.full((batch,), path_len, jnp.int32),
                              executor.world_of(scenes), keys)
                # a detection without a true touch (a false alarm) has no point to compare with
                link = np.asarray(ex.truth.contact_link)
                hit = np.flatnonzero(np.asarray(ex.contact) & (link >= 1) & (link <= 6))
                if len(hit):
                    hits[d].append(jax.tree.map(lambda x, h=hit: x[h], ex))
                    bar.update(min(len(hit), want - held[d]))
                    held[d] += len(hit)
            round_ += 1
    out = {}
    for d in domains:
        every = jax.tree.map(lambda *xs: jnp.concatenate(xs), *hits[d])
        out[d] = [(grids[d], jax.tree.map(lambda x, i=i: x[i * size:(i + 1) * size], every))
                  for i in range(groups_per_domain)]
    return out


# ---------------------------------------------------------------------------------------------
# Evaluation


def localizers(estimators, variants, particles: int):
    """{name: (class, config)} for every estimator × variant ("cpf all", "posterior none", ...)."""
    bases = {"cpf": (CPFLocalizer, CPFConfig(n_particles=particles)),
             "posterior": (PosteriorLocalizer, PosteriorConfig())}
    return {f"{e} {v}": (bases[e][0], variant_config(bases[e][1], VARIANTS[v]))
            for e in estimators for v in variants}


def evaluate(robot, groups, estimators: dict, seed: int) -> dict:
    """groups: [(grid, Execution)] -> {name: errors (N,), on_link (N,), link (N,), batch_s}."""
    results = {}
    for name, (cls, config) in estimators.items():
        built = {}
        errs, on_link, links, times = [], [], [], []
        for i, (grid, ex) in enumerate(tqdm(groups, desc=name, unit="batch", leave=False)):
            if id(grid) not in built:
                built[id(grid)] = cls(grid, robot, config)
            b = ex.contact.shape[0]
            keys = jax.random.split(jax.random.fold_in(jax.random.key(seed), i), b)
            known = jnp.zeros((b,) + grid.shape, bool)  # nothing known before (free: the record's)
            t = time.perf_counter()
            est = built[id(grid)](ex, known, keys)
            jax.block_until_ready(est.point)
            times.append(time.perf_counter() - t)
            err = np.linalg.norm(np.asarray(est.point) - np.asarray(ex.truth.contact_point), axis=-1)
            errs.append(np.where(np.asarray(est.valid), err, np.inf))
            on_link.append(np.asarray(est.link) == np.asarray(ex.truth.contact_link))
            links.append(np.asarray(ex.truth.contact_link))
        results[name] = dict(errors=np.concatenate(errs), on_link=np.concatenate(on_link),
                             link=np.concatenate(links), batch_s=times)
    return results


def _stats(e, on_link) -> dict:
    return dict(n=int(len(e)), within_4cm=float(np.mean(e < 0.04)),
                within_2cm=float(np.mean(e < 0.02)), median_error_m=float(np.median(e)),
                on_true_link=float(np.mean(on_link)), invalid=int(np.sum(~np.isfinite(e))))


def summarize(results: dict) -> dict:
    """{name: stats overall, per_link {1..6: stats}, s_per_batch_warm}, and each estimator's
    gain in points within 4 cm of all refinements over none."""
    table = {}
    for name, r in results.items():
        row = _stats(r["errors"], r["on_link"])
        row["per_link"] = {str(k): _stats(r["errors"][r["link"] == k], r["on_link"][r["link"] == k])
                           for k in range(1, 7) if np.any(r["link"] == k)}
        # the first batch includes compilation
        row["s_per_batch_warm"] = float(np.median(r["batch_s"][1:])) if len(r["batch_s"]) > 1 \
            else None
        table[name] = row
    gains = {}
    for e in ESTIMATORS:
        if f"{e} all" in table and f"{e} none" in table:
            gains[e] = round(100 * (table[f"{e} all"]["within_4cm"]
                                    - table[f"{e} none"]["within_4cm"]), 1)
    return {"variants": table, "gain_points": gains}


def figure(results: dict, table: dict, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.2))
    for name, r in results.items():
        e = np.sort(np.minimum(r["errors"], 1.0)) * 100
        ax1.plot(e, np.arange(1, len(e) + 1) / len(e), label=name,
                 ls="--" if name.startswith("cpf") else "-")
    ax1.axvline(4, color="k", ls=":", lw=1)
    ax1.set(xlim=(0, 30), xlabel="localization error (cm)", ylabel="fraction of contacts",
            title="error CDF")
    ax1.legend(fontsize=7)
    names = list(results)
    ax2.bar(names, [100 * table["variants"][n]["within_4cm"] for n in names],
            color=["tab:gray" if n.startswith("cpf") else "tab:blue" for n in names])
    ax2.axhline(73, color="tab:red", ls="--", lw=1, label="paper, real UR10e (73 %)")
    ax2.set(ylabel="% within 4 cm", ylim=(0, 100), title="within 4 cm")
    ax2.tick_params(axis="x", rotation=60, labelsize=7)
    ax2.legend(loc="upper right")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def run(source: str = "loop", contacts: int = 200, seed: int = 0, batch: int = 25,
        particles: int = 250, domains: tuple[str, ...] = ("pipes", "shelf"), out: Path = OUT,
        make_figure: bool = True, variants: tuple[str, ...] = tuple(VARIANTS),
        estimators: tuple[str, ...] = ESTIMATORS, configs: dict | None = None) -> dict:
    """Evaluate every estimator × variant on one source's contacts; write and return the record.
    For the loop source `contacts` is the number of scenes per domain. configs: {domain: its
    settings dataclass} (a domain not named: its defaults)."""
    t0 = time.perf_counter()
    robot = robot_lib.ur10e()
    configs = {d: (configs or {}).get(d) or scene_lib.get_domain(d).config_class()
               for d in domains}
    extra = {}
    if source == "uniform":
        _, groups, drawn = uniform_batches(robot, contacts, seed, batch)
        by_domain = None
        extra["drawn"] = drawn
    elif source == "loop":
        by_domain = loop_batches(robot, contacts, seed, batch, domains, configs)
        groups = None
    elif source == "mjx":
        by_domain = mjx_batches(robot, contacts, seed, batch, list(domains), configs=configs)
        groups = None
    else:
        raise SettingError("source", source, " or ".join(SOURCES))
    built = localizers(estimators, variants, particles)
    grouped = {"all": groups} if by_domain is None else \
        {d: by_domain[d] for d in domains if by_domain[d]}
    if source == "mjx":
        delay = np.concatenate([np.atleast_1d(np.asarray(ex.truth.detection_delay_s))
                                for g in grouped.values() for _, ex in g])
        delay = delay[delay >= 0]
        extra["detection_delay_s"] = None if not len(delay) else dict(
            median=float(np.median(delay)), p90=float(np.percentile(delay, 90)), n=int(len(delay)))
    out.mkdir(parents=True, exist_ok=True)
    where = "" if source == "uniform" else "_" + "-".join(domains)
    stem = f"{source}{where}_{slug(device_name())}"

    def write(results: dict, complete: bool) -> dict:
        """The record of the estimators evaluated so far (a call cut short keeps them)."""
        tables = {k: summarize(r) for k, r in results.items()}
        done = next(iter(results.values()))  # every group holds the same estimators
        record = dict(
            source=source, contacts={k: tables[k]["variants"][next(iter(r))]["n"]
                                     for k, r in results.items()},
            seed=seed, batch=batch, complete=complete,
            domain_configs=None if source == "uniform" else
            {d: dataclasses.asdict(c) for d, c in configs.items()},
            noise_model=dict(
                posterior_residual_std=list(PosteriorConfig().residual_std),
                posterior_fit="RMS per joint of the observer's free-motion residual "
                              "(contact.synthetic.free_motion_windows): model-error bias and "
                              "filtered sensor noise",
                cpf_residual_std=list(CPFConfig().residual_std),
                cpf_assumed="the sensor noise (robot.params.TORQUE_NOISE_NM)"),
            settings={name: dataclasses.asdict(cfg) for name, (_, cfg) in built.items()
                      if name in done},
            results=tables, goal=dict(loop_within_4cm=0.90, uniform_within_4cm=0.73,
                                      gain_points=10),
            wall_s=round(time.perf_counter() - t0, 1), device=device_name(),
            jax=jax.__version__, date=time.strftime("%Y-%m-%d %H:%M:%S"), **extra)
        (out / f"{stem}.json").write_text(json.dumps(record, indent=1) + "\n")
        return record

    results = {k: {} for k in grouped}
    for name, localizer in built.items():
        for k, g in grouped.items():
            results[k].update(evaluate(robot, g, {name: localizer}, seed))
        write(results, complete=False)
    if "posterior" in estimators:  # ceilings that read the truth on purpose (contact_bounds)
        extra["bounds"] = {k: summarize_bounds(bound_errors(robot, g)) for k, g in grouped.items()}
        extra["refinement_reach"] = {k: refinement_reach(robot, g) for k, g in grouped.items()}
    record = write(results, complete=True)
    tables, n = record["results"], record["contacts"]
    if make_figure:
        for k, r in results.items():
            suffix = "" if k == "all" else f"_{k}"
            figure(r, tables[k], out / f"{stem}{suffix}.png",
                   f"{n[k]} {source} contacts{'' if k == 'all' else ' (' + k + ')'} "
                   f"({device_name()})")
    print(f"{source} contacts {n} ({record['wall_s']} s, {device_name()})")
    for k, t in tables.items():
        print(f"-- {k}")
        print(f"{'variant':<30}{'<4 cm':>8}{'<2 cm':>8}{'median':>10}{'link':>8}")
        for name, row in t["variants"].items():
            print(f"{name:<30}{100 * row['within_4cm']:>7.1f}%{100 * row['within_2cm']:>7.1f}%"
                  f"{100 * row['median_error_m']:>8.1f}cm{100 * row['on_true_link']:>7.1f}%")
        print(f"refinements add (points within 4 cm): {t['gain_points']}")
        for name, b in extra.get("bounds", {}).get(k, {}).items():
            links = " ".join(f"{j}:{100 * v:.0f}%" for j, v in b["per_link"].items())
            print(f"bound {name:<24}{100 * b['within_4cm']:>7.1f}%  per link {links}")
    print(f"-> {out / stem}.json")
    return record


def options(cfg: DictConfig) -> dict:
    """Composed config -> `run`'s keyword arguments (plain values), checked."""
    if cfg.source not in SOURCES:
        raise SettingError("source", cfg.source, " or ".join(SOURCES))
    for key in ("contacts", "batch", "particles"):
        if cfg[key] < 1:
            raise SettingError(key, cfg[key], ">= 1")
    if cfg.seed < 0:
        raise SettingError("seed", cfg.seed, ">= 0")
    for key, known in (("variants", tuple(VARIANTS)), ("estimators", ESTIMATORS)):
        chosen = tuple(cfg[key])
        unknown = [v for v in chosen if v not in known]
        if unknown or not chosen:
            raise SettingError(key, list(chosen), f"a non-empty list of {', '.join(known)}")
    domain = str(cfg.domain.name)
    return dict(source=str(cfg.source), contacts=int(cfg.contacts), seed=int(cfg.seed),
                batch=int(cfg.batch), particles=int(cfg.particles), domains=(domain,),
                out=Path(value(cfg, "out")), make_figure=bool(cfg.figure),
                variants=tuple(cfg.variants), estimators=tuple(cfg.estimators),
                configs={domain: domain_config_of(cfg.domain)})


def main(argv: list[str]) -> dict:
    """`python -m experiments.contact_eval ARGV...` without a Hydra job (tests, notebooks)."""
    return run(**options(compose("contact_eval", argv)))


@hydra.main(config_path=str(CONFIG_DIR), config_name="contact_eval", version_base="1.3")
@one_line_errors
def cli(cfg: DictConfig) -> None:
    run(**options(cfg))


if __name__ == "__main__":
    launch(cli, "experiments.contact_eval", {
        "--domains": "domain={} (one per job; -m domain=pipes,shelf for both)",
        "--preset": "domain.preset={}", "--no-figure": "figure=false",
        "--variants": "'variants=[{}]'", "--estimators": "'estimators=[{}]'"})
