"""Benchmark of the contact particle filter (one update of 250 particles, and batched rates)
and, beside it, the exhaustive posterior (`contact=posterior`) on the same contacts.

    python -m experiments.bench cpf [--batches 1,16,64 --particles 250 --iterations 15]
        [--no-posterior]

One update = weigh every particle (its friction-cone NNLS), resample, perturb and project to
the surface. Its time is the difference between full filters of `iterations` and of 1 update
divided by iterations − 1 (so the fixed costs, the surface points at q, the first generation
and the estimate, drop out); both are reported. Batched: the filter vmapped over B contacts,
particle updates/s = B × particles × iterations / time. Median of 5 calls after a warm-up;
noise-free wrist contacts (`tests/contact`'s model). The posterior: one estimate scores every
surface sample (batched NNLS) and decides by mass within 4 cm; posterior_ms is its time per
batch of B contacts (no refinements, as the filter here). Writes
results/bench/cpf_<device>.json. On the GPU: --batches 1,64,256,1024,4096.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

import blindjax.robot as robot_lib
from blindjax.contact.cpf import CPFConfig, filter_estimate
from blindjax.contact.posterior import PosteriorConfig, estimate_one
from experiments.runner.bench_io import timed, write_bench


def wrist_contacts(robot, n: int, seed: int = 0):
    """q (n, 6) and residual τ = Jᵀf (n, 6) of 30 N normal forces on links 4–6."""
    rng = np.random.default_rng(seed)
    link = np.asarray(robot.surface_link)
    q = rng.uniform(np.asarray(robot.q_min), np.asarray(robot.q_max), (n, 6)).astype(np.float32)
    sample = rng.choice(np.flatnonzero(link >= 4), n)
    normal = np.asarray(jax.vmap(robot_lib.surface_points, in_axes=(None, 0))(robot, q)[1])
    normal = normal[np.arange(n), sample]
    jac = np.asarray(jax.vmap(robot_lib.point_jacobian, in_axes=(None, 0, 0, 0))(
        robot, q, link[sample], robot.surface_local[sample]))[:, :3]
    return jnp.asarray(q), jnp.asarray(np.einsum("nij,ni->nj", jac, -30.0 * normal), jnp.float32)


def batched_filter(robot, config: CPFConfig):
    weights = jnp.ones(7, jnp.float32)

    def one(q, r, key):
        return filter_estimate(robot, q, r, key, None, None, None, weights, config).point

    return jax.jit(jax.vmap(one))


def batched_posterior(robot, config: PosteriorConfig):
    weights = jnp.ones(7, jnp.float32)

    def one(q, r):
        return estimate_one(robot, q, None, r, None, None, weights, config).point

    return jax.jit(jax.vmap(one))


def add_arguments(ap):
    ap.add_argument("--batches", default="1,16,64")
    ap.add_argument("--particles", type=int, default=250)
    ap.add_argument("--iterations", type=int, default=15)
    ap.add_argument("--no-posterior", action="store_true")


def run(args):
    batches = [int(b) for b in args.batches.split(",")]
    robot = robot_lib.ur10e()
    base = CPFConfig(n_particles=args.particles, iterations=args.iterations, admissible=False,
                     unexplored=False, link_estimator=False)
    one_update = dataclasses.replace(base, iterations=1)
    posterior = PosteriorConfig(admissible=False, unexplored=False, link_estimator=False)
    q, r = wrist_contacts(robot, max(batches))
    rows = []

    def write(echo: bool):  # after every batch, so that a run cut short keeps what it measured
        return write_bench("cpf", dict(
            particles=args.particles, iterations=args.iterations, n_rays=base.n_rays, rows=rows,
            posterior=None if args.no_posterior else dict(
                radius_m=posterior.radius_m, top_k=posterior.top_k,
                residual_std=list(posterior.residual_std)),
            goal="<= 1 ms per update of 250 particles at B = 1 on one H100"), echo=echo)

    for b in batches:
        keys = jax.random.split(jax.random.key(0), b)
        full = timed(batched_filter(robot, base), q[:b], r[:b], keys)
        single = timed(batched_filter(robot, one_update), q[:b], r[:b], keys)
        update = (full - single) / (args.iterations - 1)
        rows.append(dict(batch=b, filter_ms=1e3 * full, filter_1_update_ms=1e3 * single,
                         update_ms=1e3 * update,
                         particle_updates_per_s=b * args.particles / update,
                         filters_per_s=b / full))
        print(f"B={b}: filter {1e3 * full:.2f} ms, one update {1e3 * update:.3f} ms, "
              f"{b * args.particles / update:.3g} particle updates/s")
        if not args.no_posterior:
            post = timed(batched_posterior(robot, posterior), q[:b], r[:b])
            rows[-1].update(posterior_ms=1e3 * post, posteriors_per_s=b / post,
                            surface_samples=int(robot.surface_link.shape[0]))
            print(f"B={b}: posterior {1e3 * post:.2f} ms ({b / post:.3g} estimates/s)")
        write(echo=False)
    write(echo=True)

