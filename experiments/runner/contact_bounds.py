"""Ceilings of the posterior estimator on a set of contacts: diagnostics that read the truth on
purpose (never an estimator, never in a localizer's input), so that a missed accuracy goal can
be told apart into what the residual cannot say and what the decision rule gets wrong.

For each contact, with the posterior's likelihood and masks (`contact.posterior.log_posterior`):
  decided               the posterior's own decision (`decide`): its error as estimated;
  true link             the same, told the true link (one-hot link weights);
  best of top_k         the candidate nearest the truth among the top_k the decision chooses
                        from (a perfect decision rule);
  true link, best of top_k   both: what this likelihood can give at most.
"""

from __future__ import annotations

import experiments.runner.fast_compile  # noqa: F401  (before JAX starts: blindjax's imports start it)

# isort: split
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from blindjax.contact.cpf import N_LINKS, motion_direction, refinement_masks
from blindjax.contact.posterior import PosteriorConfig, decide, log_posterior

BOUNDS = ("decided", "true link", "best of top_k", "true link, best of top_k")


def _errors_fn(robot, grid, config: PosteriorConfig):
    def errors(log_w, points, dist):
        best = decide(log_w, points, config.radius_m, config.top_k)
        _, cand = jax.lax.top_k(log_w, min(config.top_k, log_w.shape[0]))
        ok = jnp.isfinite(log_w)
        return (jnp.where(ok[best], dist[best], jnp.inf),
                jnp.min(jnp.where(ok[cand], dist[cand], jnp.inf)))

    def one(q, qd, residual, known, truth, link):
        # uniform link weights add log 1 = 0, so telling the true link only adds its mask
        log_w, points, _ = log_posterior(robot, q, qd, residual, known, grid,
                                         jnp.ones(N_LINKS), config)
        dist = jnp.linalg.norm(points - truth, axis=-1)
        decided, best = errors(log_w, points, dist)
        on_link = jax.nn.one_hot(link, N_LINKS)[robot.surface_link]
        told, told_best = errors(log_w + jnp.log(on_link), points, dist)
        return jnp.stack([decided, told, best, told_best])

    return jax.jit(jax.vmap(one))


def bound_errors(robot, groups, config: PosteriorConfig | None = None) -> dict:
    """groups: [(grid, Execution)] -> {bound name: errors (N,) in m, "link": true links (N,)}.
    Known free is what `evaluate` gives the localizers: the execution's own `free`. config:
    the posterior's settings (default: `contact=posterior`'s)."""
    config = config or PosteriorConfig()
    done = _per_contact(groups, config, lambda grid: _errors_fn(robot, grid, config),
                        "contact_point", "contact_link")
    errors = np.concatenate([np.where(np.asarray(ex.contact)[:, None], e, np.inf)
                             for ex, e in done])
    return {**{name: errors[:, i] for i, name in enumerate(BOUNDS)},
            "link": np.concatenate([np.asarray(ex.truth.contact_link) for ex, _ in done])}


def _per_contact(groups, config: PosteriorConfig, make_fn, *truth: str):
    """[(Execution, make_fn(grid)(q, q̇, residual, known free, *truth fields) (N, k))] over
    groups [(grid, Execution)]; one jitted function per grid, the residual window reduced as
    the posterior reduces it."""
    fns, done = {}, []
    for grid, ex in groups:
        if id(grid) not in fns:
            fns[id(grid)] = make_fn(grid)
        s = ex.signals
        residual = jnp.mean(jnp.asarray(s.residual)[:, -config.residual_samples:], axis=1)
        out = fns[id(grid)](s.q[:, -1], motion_direction(ex), residual,
                            jnp.asarray(ex.free, bool), *(getattr(ex.truth, f) for f in truth))
        done.append((ex, np.asarray(out)))
    return done


def summarize_bounds(found: dict) -> dict:
    """{bound: {within_4cm, within_2cm, per_link {k: within_4cm}}}."""
    link = found["link"]
    return {name: dict(within_4cm=float(np.mean(found[name] < 0.04)),
                       within_2cm=float(np.mean(found[name] < 0.02)),
                       per_link={str(k): float(np.mean(found[name][link == k] < 0.04))
                                 for k in range(1, 7) if np.any(link == k)})
            for name in BOUNDS}


REACH = ("misses", "misses a refinement disfavours", "truths a refinement disfavours")


def _reach_fn(robot, grid, config: PosteriorConfig):
    bare = dataclasses.replace(config, admissible=False, unexplored=False)

    def one(q, qd, residual, known, truth):
        log_w, points, normals = log_posterior(robot, q, qd, residual, known, grid,
                                               jnp.ones(N_LINKS), bare)
        moving_in, unexplored = refinement_masks(robot, q, qd, known, grid, normals, points,
                                                 config.unexplored_probe_m)
        flagged = ~moving_in | ~unexplored
        best = decide(log_w, points, config.radius_m, config.top_k)
        dist = jnp.linalg.norm(points - truth, axis=-1)
        nearest = jnp.argmin(dist)
        return jnp.stack([dist[best] >= 0.04, (dist[best] >= 0.04) & flagged[best],
                          flagged[nearest]])

    return jax.jit(jax.vmap(one))


def refinement_reach(robot, groups, config: PosteriorConfig | None = None) -> dict:
    """What the refinements have to act on, read from the truth on purpose. Of the posterior
    without refinements: the contacts it misses (4 cm); those misses whose decided sample a
    refinement disfavours (moving away from the contact, or its probe voxel known free), the
    wrong decisions a refinement can veto directly (elsewhere it can only shift the decision
    through the mass of the decided sample's neighbours); and the contacts whose true point's
    nearest sample a refinement disfavours (what the refinements can cost).
    groups as `bound_errors`'s -> {REACH name: fraction of all contacts, "n": contacts}."""
    config = config or PosteriorConfig()
    done = _per_contact(groups, config, lambda grid: _reach_fn(robot, grid, config),
                        "contact_point")
    flags = np.concatenate([r[np.asarray(ex.contact)] for ex, r in done]).astype(bool)
    return {**{name: float(flags[:, i].mean()) for i, name in enumerate(REACH)},
            "n": int(len(flags))}
