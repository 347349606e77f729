"""How well the contact particle filter localizes contacts, with its refinements and without.

    python -m experiments.contact_eval [--source synthetic|mjx] [--contacts 200] [--seed 0]
        [--domains pipes,shelf] [--particles 250] [--batch 25] [--out results/contact_eval]

For every variant — all refinements on, none, and each alone (admissible, unexplored,
link_estimator) — it runs `contact=cpf`'s localizer (`CPFLocalizer`, the loop's own stage)
on the same contacts and keys, and reports the fraction of estimates within 4 cm (the paper's
measure: 73 % on the real UR10e with the refinements, +20 points from them) and 2 cm, the
median error, and the fraction on the true link; beside them the exhaustive reference for
"none" and "all": the maximum-likelihood surface sample by brute force over every candidate
(argmin ℓ − 2 log w_link), the best a single-residual estimator can do, which the filter
approximates. Prints a table, writes
results/contact_eval/<source>[_<domains>]_<device>.json and a figure (the error CDF of each variant and
the within-4 cm bars) beside it.

Sources of contacts:
  mjx        the registered `mjx` backend through the `Executor` protocol: scenes of each
             domain, straight and perturbed start-to-goal paths executed, the executions that
             stopped at a contact kept; the estimate is compared with
             `execution.truth.contact_point`. Known free: what the execution's completed
             edges certified (`execution.free`), as on the loop's first contact.
  synthetic  `blindjax.contact.link_estimator.synthetic_contacts` (the link estimator's
             training model; other seeds): held force, the observer's response, sensor noise
             and model-error bias. Known free: the voxels the robot's surface samples passed
             through over the last 0.05–0.5 rad of its motion (the earlier, certified part of
             the path), less those within 3 cm of the contact (the obstacle is there).

On the GPU, 500+ MJX contacts (one domain per call keeps each under 10 minutes; scenes are
generated on the host, ~1 s each on a CPU):
    python -m experiments.contact_eval --source mjx --domains pipes --contacts 300 --batch 200
    python -m experiments.contact_eval --source mjx --domains shelf --contacts 300 --batch 200

On a 2-core CPU: 200 synthetic contacts take ~3 min (all five variants); the MJX source ~1–2
min per batch of 2 scenes (3 contacts, two variants, 64 particles: 5 min).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from tqdm import tqdm

import blindjax.robot as robot_lib
from blindjax.contact import link_estimator as le
from blindjax.contact.cpf import (
    N_LINKS,
    CPFConfig,
    CPFLocalizer,
    candidate_samples,
    friction_cone_cost,
    motion_direction,
)
from blindjax.sim import MjxBackend
from blindjax.sim.execution import Execution, ExecutionTruth, JointSignals
from blindjax.world import VoxelGrid
from experiments.bench import device_name

OUT = Path("results/contact_eval")
REFINEMENTS = ("admissible", "unexplored", "link_estimator")
VARIANTS = {"all": REFINEMENTS, "none": (), **{f"{r} only": (r,) for r in REFINEMENTS}}
"""Variant name -> the refinements it switches on."""
SYNTHETIC_GRID = VoxelGrid.create((-1.5, -1.5, -1.2), (150, 150, 130), 0.02)
"""The arm's reach (1.3 m) around the base at the domains' 2 cm voxels."""
SWEEP_RAD = np.linspace(0.05, 0.5, 10)
CLEAR_M = 0.03


def slug(name: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", name.lower()).strip("-")[:40]


def variant_config(base: CPFConfig, refinements) -> CPFConfig:
    return dataclasses.replace(base, **{r: r in refinements for r in REFINEMENTS})


# ---------------------------------------------------------------------------------------------
# Synthetic contacts as execution records


def swept_known_free(robot, grid: VoxelGrid, q, qd, point) -> jax.Array:
    """(X, Y, Z) bool: voxels holding a surface sample at q − d q̇/‖q̇‖, d ∈ SWEEP_RAD, less
    those within CLEAR_M of the contact point (one contact; vmap it)."""
    back = q[None, :] - jnp.asarray(SWEEP_RAD, q.dtype)[:, None] * (qd / jnp.linalg.norm(qd))
    pts = jax.vmap(lambda x: robot_lib.surface_points(robot, x)[0])(back).reshape(-1, 3)
    flat = grid.flat_index(grid.world_to_index(pts))  # grid.size outside
    free = jnp.zeros(grid.size + 1, bool).at[flat].set(True)[:-1].reshape(grid.shape)
    near = jnp.sum(jnp.square(grid.centers() - point), axis=-1) <= CLEAR_M ** 2
    return free & ~near


def synthetic_executions(robot, data: le.SyntheticContacts, grid: VoxelGrid) -> Execution:
    """`Execution` records (B leading) of synthetic contacts: the window as the signals, q and
    q̇ held over it, the swept known free as `free`, the truth filled in."""
    b, w = data.residual.shape[:2]
    # the stopped edge's start: SWEEP_RAD[0] back along the motion (`cpf.motion_direction`)
    q_end = data.q - SWEEP_RAD[0] * data.qd / jnp.linalg.norm(data.qd, axis=-1, keepdims=True)
    free = jax.jit(jax.vmap(lambda q, qd, p: swept_known_free(robot, grid, q, qd, p)))(
        data.q, data.qd, data.point)
    signals = JointSignals(t=jnp.broadcast_to(jnp.arange(w, dtype=jnp.float32) * 0.002, (b, w)),
                           q=jnp.repeat(data.q[:, None], w, 1), qd=jnp.repeat(data.qd[:, None], w, 1),
                           tau=jnp.zeros_like(data.residual), residual=data.residual)
    return Execution(
        reached=jnp.zeros(b, bool), contact=jnp.ones(b, bool), n_done=jnp.zeros(b, jnp.int32),
        failed_edge=jnp.zeros(b, jnp.int32), q_col=data.q, q_end=q_end, exec_s=jnp.zeros(b),
        path_length=jnp.zeros(b), free=free, signals=signals,
        truth=ExecutionTruth(contact_point=data.point, contact_link=data.link,
                             first_link=data.link))


def synthetic_batches(robot, n: int, seed: int, batch: int):
    """(grid, [Execution]) for n synthetic contacts in batches (seeds apart from training's)."""
    data = le.synthetic_contacts(robot, n, 1_000_003 + seed)
    out = []
    for k in range(0, n, batch):
        part = jax.tree.map(lambda x, k=k: x[k:k + batch], data)
        out.append(synthetic_executions(robot, part, SYNTHETIC_GRID))
    return SYNTHETIC_GRID, out


# ---------------------------------------------------------------------------------------------
# MJX contacts through the Executor protocol


def mjx_batches(robot, n: int, seed: int, batch: int, domains: list[str], path_len: int = 8):
    """{domain: (grid, [Execution with contact])} until n contacts are held over the domains.

    Paths: the straight start-to-goal motion (scenes are blocked: it meets an obstacle) and,
    after the first round, the same with its inner vertices perturbed by N(0, 0.15²) rad,
    so that contacts fall on different links and points.
    """
    from blindjax.loop import task_of
    from blindjax.world import scenes as scene_lib

    out = {d: [] for d in domains}
    held, round_ = 0, 0
    rng = np.random.default_rng(seed)
    backends = {}
    with tqdm(total=n, desc="mjx contacts", unit="contact") as bar:
        while held < n:
            for d in domains:
                grid = scene_lib.get_domain(d).grid()
                if d not in backends:
                    backends[d] = MjxBackend(grid, robot)
                executor = backends[d]
                seeds = rng.integers(0, 2 ** 31 - 1, batch).astype(np.uint32)
                scenes = scene_lib.sample_seeds(d, seeds)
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
                    out[d].append((grid, jax.tree.map(lambda x, h=hit: x[h], ex)))
                    held += len(hit)
                    bar.update(len(hit))
            round_ += 1
    return out


# ---------------------------------------------------------------------------------------------
# Evaluation


def evaluate(robot, groups, base: CPFConfig, seed: int, variants=tuple(VARIANTS)) -> dict:
    """groups: [(grid, Execution)] -> {variant: errors (N,), on_link (N,) bool, s per batch}."""
    results = {}
    for name in variants:
        refinements = VARIANTS[name]
        config = variant_config(base, refinements)
        localizers = {}
        errs, on_link, times = [], [], []
        for i, (grid, ex) in enumerate(tqdm(groups, desc=name, unit="batch", leave=False)):
            key = id(grid)
            if key not in localizers:
                localizers[key] = CPFLocalizer(grid, robot, config)
            b = ex.contact.shape[0]
            keys = jax.random.split(jax.random.fold_in(jax.random.key(seed), i), b)
            known = jnp.zeros((b,) + grid.shape, bool)  # nothing known before (free: the record's)
            t = time.perf_counter()
            est = localizers[key](ex, known, keys)
            jax.block_until_ready(est.point)
            times.append(time.perf_counter() - t)
            err = np.linalg.norm(np.asarray(est.point) - np.asarray(ex.truth.contact_point), axis=-1)
            errs.append(np.where(np.asarray(est.valid), err, np.inf))
            on_link.append(np.asarray(est.link) == np.asarray(ex.truth.contact_link))
        results[name] = dict(errors=np.concatenate(errs), on_link=np.concatenate(on_link),
                             batch_s=times)
    return results


def exhaustive_points(robot, grid, ex: Execution, config: CPFConfig, estimator) -> jax.Array:
    """(B, 3) the maximum-likelihood surface sample of each contact over every candidate the
    config's refinements allow: argmin ℓ − 2 log w_link (the filter's target, found by brute
    force; the reference the CPF is measured against)."""
    n = robot.surface_link.shape[0]

    def one(q, qd, residual, known_free):
        pts, normals = robot_lib.surface_points(robot, q)
        weights = (jnp.ones(N_LINKS, jnp.float32) if estimator is None
                   else estimator.link_weights(residual, q, config.link_estimator_floor))
        allowed = candidate_samples(robot, q, qd, known_free, grid, weights, normals, pts, config)
        r = jnp.mean(residual[-config.residual_samples:], axis=0)  # as the filter reads it
        cost = friction_cone_cost(robot, q, jnp.arange(n), normals, r, config)
        cost = cost - 2.0 * jnp.log(weights[robot.surface_link])
        return pts[jnp.argmin(jnp.where(allowed, cost, jnp.inf))]

    return jax.jit(jax.vmap(one))(ex.signals.q[:, -1], motion_direction(ex),
                                  ex.signals.residual, ex.free)


def evaluate_exhaustive(robot, groups, base: CPFConfig, variants) -> dict:
    """{"exhaustive <variant>": errors, on_link} for the variants given (brute force)."""
    results = {}
    for name in variants:
        config = variant_config(base, VARIANTS[name])
        estimator = le.load(config.link_estimator_checkpoint or None) \
            if config.link_estimator else None
        errs = []
        for grid, ex in tqdm(groups, desc=f"exhaustive {name}", unit="batch", leave=False):
            p = exhaustive_points(robot, grid, ex, config, estimator)
            errs.append(np.linalg.norm(np.asarray(p) - np.asarray(ex.truth.contact_point), axis=-1))
        results[f"exhaustive {name}"] = dict(errors=np.concatenate(errs), on_link=None,
                                             batch_s=[])
    return results


def summarize(results: dict) -> dict:
    table = {}
    for name, r in results.items():
        e = r["errors"]
        table[name] = dict(
            refinements=list(VARIANTS[name.removeprefix("exhaustive ")]), n=int(len(e)),
            within_4cm=float(np.mean(e < 0.04)), within_2cm=float(np.mean(e < 0.02)),
            median_error_m=float(np.median(e)),
            on_true_link=None if r["on_link"] is None else float(np.mean(r["on_link"])),
            invalid=int(np.sum(~np.isfinite(e))),
            # the first batch includes compilation
            s_per_batch_warm=float(np.median(r["batch_s"][1:])) if len(r["batch_s"]) > 1 else None)
    if "all" in table and "none" in table:
        table["gain_points"] = round(
            100 * (table["all"]["within_4cm"] - table["none"]["within_4cm"]), 1)
    return table


def figure(results: dict, table: dict, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    for name, r in results.items():
        e = np.sort(np.minimum(r["errors"], 1.0)) * 100
        ax1.plot(e, np.arange(1, len(e) + 1) / len(e), label=name,
                 ls="--" if name.startswith("exhaustive") else "-")
    ax1.axvline(4, color="k", ls=":", lw=1)
    ax1.set(xlim=(0, 30), xlabel="localization error (cm)", ylabel="fraction of contacts",
            title="error CDF")
    ax1.legend()
    names = list(results)
    ax2.bar(names, [100 * table[n]["within_4cm"] for n in names],
            color=["tab:gray" if n.startswith("exhaustive") else "tab:blue" for n in names])
    ax2.axhline(73, color="tab:red", ls="--", lw=1, label="paper, real UR10e (73 %)")
    ax2.set(ylabel="% within 4 cm", ylim=(0, 100), title="within 4 cm")
    ax2.tick_params(axis="x", rotation=25)
    ax2.legend(loc="upper right")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def run(source: str = "synthetic", contacts: int = 200, seed: int = 0, batch: int = 25,
        particles: int = 250, domains: tuple[str, ...] = ("pipes", "shelf"), out: Path = OUT,
        make_figure: bool = True, variants: tuple[str, ...] = tuple(VARIANTS)) -> dict:
    t0 = time.perf_counter()
    robot = robot_lib.ur10e()
    if source == "synthetic":
        grid, exs = synthetic_batches(robot, contacts, seed, batch)
        groups = [(grid, ex) for ex in exs]
        per_domain = detection_delay = None
    elif source == "mjx":
        by_domain = mjx_batches(robot, contacts, seed, batch, list(domains))
        groups = [g for d in domains for g in by_domain[d]]
        per_domain = {d: int(sum(ex.contact.shape[0] for _, ex in by_domain[d])) for d in domains}
        detection_delay = None  # first true touch to detection (s), from the record's truth
        delay = np.concatenate([np.atleast_1d(np.asarray(ex.truth.detection_delay_s))
                                for _, ex in groups])
        delay = delay[delay >= 0]
        if len(delay):
            detection_delay = dict(median=float(np.median(delay)),
                                   p90=float(np.percentile(delay, 90)), n=int(len(delay)))
    else:
        raise ValueError(f"--source must be synthetic or mjx, got {source!r}")
    base = CPFConfig(n_particles=particles)
    results = evaluate(robot, groups, base, seed, variants)
    results.update(evaluate_exhaustive(robot, groups, base, [v for v in ("none", "all")
                                                             if v in variants]))
    table = summarize(results)
    record = dict(source=source, contacts=int(sum(ex.contact.shape[0] for _, ex in groups)),
                  contacts_per_domain=per_domain, detection_delay_s=detection_delay,
                  seed=seed, batch=batch,
                  cpf={k: v for k, v in dataclasses.asdict(base).items()
                       if k not in REFINEMENTS},
                  variants=table, goal=dict(within_4cm=0.73, gain_points=15),
                  wall_s=round(time.perf_counter() - t0, 1), device=device_name(),
                  jax=jax.__version__, date=time.strftime("%Y-%m-%d %H:%M:%S"))
    out.mkdir(parents=True, exist_ok=True)
    where = "" if source == "synthetic" else "_" + "-".join(domains)
    stem = f"{source}{where}_{slug(device_name())}"
    (out / f"{stem}.json").write_text(json.dumps(record, indent=1) + "\n")
    if make_figure:
        figure(results, table, out / f"{stem}.png",
               f"CPF on {record['contacts']} {source} contacts ({device_name()})")
    print(f"{record['contacts']} {source} contacts, {particles} particles "
          f"({record['wall_s']} s, {device_name()})")
    print(f"{'variant':<22}{'<4 cm':>8}{'<2 cm':>8}{'median':>10}{'link':>8}")
    for name in results:
        r = table[name]
        link = "" if r["on_true_link"] is None else f"{100 * r['on_true_link']:>7.1f}%"
        print(f"{name:<22}{100 * r['within_4cm']:>7.1f}%{100 * r['within_2cm']:>7.1f}%"
              f"{100 * r['median_error_m']:>8.1f}cm{link}")
    print(f"refinements add {table.get('gain_points')} points within 4 cm -> {out / stem}.json")
    return record


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--source", choices=("synthetic", "mjx"), default="synthetic")
    ap.add_argument("--contacts", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--batch", type=int, default=25, help="contacts (synthetic) or scenes (mjx) "
                    "per batch")
    ap.add_argument("--particles", type=int, default=250)
    ap.add_argument("--domains", default="pipes,shelf")
    ap.add_argument("--out", default=str(OUT))
    ap.add_argument("--no-figure", action="store_true")
    ap.add_argument("--variants", default=",".join(VARIANTS),
                    help=f"comma-separated subset of: {', '.join(VARIANTS)}")
    args = ap.parse_args(argv)
    if args.contacts < 1 or args.batch < 1 or args.particles < 1:
        ap.error("--contacts, --batch and --particles must be >= 1")
    variants = tuple(args.variants.split(","))
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown:
        ap.error(f"unknown variant {unknown[0]!r}; known: {', '.join(VARIANTS)}")
    run(args.source, args.contacts, args.seed, args.batch, args.particles,
        tuple(args.domains.split(",")), Path(args.out), not args.no_figure, variants)


if __name__ == "__main__":
    main()
