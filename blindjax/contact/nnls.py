"""The friction-cone likelihood QP as a small non-negative least squares, solved exactly.

The contact particle filter scores a contact hypothesis by ℓ = min_{α ≥ 0} ‖Aα − b‖², with
A = Lᵀ JᵀV (V: the k rays of the linearized friction cone) and b = Lᵀ r (`contact.cpf`).
With k ≤ 8 there are at most 2⁸ supports, so instead of an iterative active-set method (its
loop count depends on the data, which vmap turns into the worst case of the batch) every
support is solved at once and the best feasible one is kept: branch-free, one fixed shape.

Why that is exact: let α* be optimal. Its fitted vector Aα* lies in the cone of A's columns,
so (Carathéodory) it is a strictly positive combination of some linearly independent
columns S. That combination is optimal and interior to the orthant of S, so the gradient
vanishes there: it is the unique unconstrained least-squares solution on S. Hence S's
candidate is feasible with the optimal cost; every other kept candidate is feasible too, so
none beats it. Supports with dependent columns are skipped (a smaller one covers them).

Each support is solved by Gram–Schmidt applied twice ("twice is enough": orthogonal to working
precision), which conditions the fit by cond(A) rather than the normal equations' cond(A)².
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

MAX_RAYS = 8


def dot_last(x, y):
    """Σ_i x[..., i] y[..., i], written out: XLA sums a short minor axis in another order
    under vmap (1 ulp), and the particle filter's resampling turns an ulp into another
    particle set. Written out, a vmapped call gives the per-item answer bit for bit."""
    terms = [x[..., i] * y[..., i] for i in range(x.shape[-1])]
    return functools.reduce(lambda u, v: u + v, terms)


def norm_last(x):
    return jnp.sqrt(dot_last(x, x))


@functools.lru_cache(maxsize=None)
def supports(k: int) -> np.ndarray:
    """(2ᵏ, k) bool: every subset of k columns, the empty one first."""
    return ((np.arange(2 ** k)[:, None] >> np.arange(k)) & 1).astype(bool)


def nnls(a, b, rtol: float | None = None):
    """min_α ‖Aα − b‖² subject to α ≥ 0, batched: a (..., m, k), b (..., m), k ≤ 8.

    Returns (alpha (..., k), cost (...,)) with cost = ‖A alpha − b‖². rtol: a column whose
    part orthogonal to the support's earlier columns is below rtol × its norm counts as
    dependent (default √eps of the dtype). Jit/vmap-able; non-finite input gives a
    non-finite cost (nothing raises inside a trace).
    """
    a, b = jnp.asarray(a), jnp.asarray(b)
    if a.ndim < 2 or b.shape[-1:] != a.shape[-2:-1]:
        raise ValueError(f"nnls needs a (..., m, k) and b (..., m), got {a.shape} and {b.shape}")
    k = a.shape[-1]
    if not 1 <= k <= MAX_RAYS:
        raise ValueError(f"nnls enumerates supports: needs 1 <= k <= {MAX_RAYS} columns, got {k}")
    dtype = jnp.result_type(a, b, jnp.float32)
    a, b = a.astype(dtype), b.astype(dtype)
    if rtol is None:
        rtol = float(np.sqrt(np.finfo(dtype).eps))

    mask = jnp.asarray(supports(k))  # (S, k)
    cols = jnp.where(mask[:, None, :], a[..., None, :, :], 0.0)  # (..., S, m, k)
    q, r = [], [[None] * k for _ in range(k)]  # orthonormal columns; R's upper triangle
    dependent = jnp.zeros(cols.shape[:-2], bool)
    diag = []
    for j in range(k):
        v = cols[..., j]
        norm0 = norm_last(v)
        for i in range(j):
            r[i][j] = jnp.zeros_like(norm0)
        for _ in range(2):
            for i in range(j):
                c = dot_last(q[i], v)
                r[i][j] = r[i][j] + c
                v = v - c[..., None] * q[i]
        norm = norm_last(v)
        independent = mask[:, j] & (norm > rtol * norm0)
        dependent = dependent | (mask[:, j] & ~independent)
        scale = jnp.where(independent, norm, 1.0)
        q.append(jnp.where(independent[..., None], v / scale[..., None], 0.0))
        diag.append(scale)

    coef = [dot_last(qj, b[..., None, :]) for qj in q]  # Qᵀb, zero off the support
    alpha = [None] * k
    for j in reversed(range(k)):  # back substitution R α = Qᵀb
        acc = coef[j]
        for i in range(j + 1, k):
            acc = acc - r[j][i] * alpha[i]
        alpha[j] = jnp.where(mask[:, j], acc / diag[j], 0.0)
    alpha = jnp.stack(alpha, axis=-1)  # (..., S, k)

    rest = dot_last(a[..., None, :, :], alpha[..., None, :]) - b[..., None, :]  # (..., S, m)
    cost = dot_last(rest, rest)  # (..., S)
    feasible = ~dependent & jnp.all(alpha >= 0.0, axis=-1)
    best = jnp.argmin(jnp.where(feasible, cost, jnp.inf), axis=-1)
    alpha = jnp.take_along_axis(alpha, best[..., None, None], axis=-2)[..., 0, :]
    cost = jnp.take_along_axis(cost, best[..., None], axis=-1)[..., 0]
    finite = jnp.all(jnp.isfinite(a), axis=(-2, -1)) & jnp.all(jnp.isfinite(b), axis=-1)
    return alpha, jnp.where(finite, cost, jnp.nan)


def cone_rays(normal, mu, k: int) -> jax.Array:
    """The k unit generators (..., k, 3) of the linearized friction cone at a surface point.

    normal: (..., 3) OUTWARD surface normal (need not be unit). The environment pushes the
    robot into its surface, so the cone's axis is −normal; each ray makes the angle atan(mu)
    with the axis, the k rays evenly spaced around it (an inscribed pyramid).
    """
    if not isinstance(k, (int, np.integer)) or not 3 <= k <= MAX_RAYS:
        raise ValueError(f"cone_rays needs an int 3 <= k <= {MAX_RAYS} (a pyramid), got {k!r}")
    if isinstance(mu, (int, float)) and not (np.isfinite(mu) and mu >= 0):
        raise ValueError(f"cone_rays needs a friction coefficient mu >= 0, got {mu!r}")
    normal = jnp.asarray(normal)
    if normal.shape[-1:] != (3,):
        raise ValueError(f"normal must have shape (..., 3), got {normal.shape}")
    axis = -normal / norm_last(normal)[..., None]
    # The coordinate axis least aligned with the cone's axis gives a well-conditioned tangent.
    helper = jax.nn.one_hot(jnp.argmin(jnp.abs(axis), axis=-1), 3, dtype=axis.dtype)
    t1 = jnp.cross(axis, helper)
    t1 = t1 / norm_last(t1)[..., None]
    t2 = jnp.cross(axis, t1)
    theta = 2.0 * np.pi * np.arange(k) / k
    cos, sin = jnp.asarray(np.cos(theta), axis.dtype), jnp.asarray(np.sin(theta), axis.dtype)
    rays = axis[..., None, :] + jnp.asarray(mu, axis.dtype)[..., None, None] * (
        cos[:, None] * t1[..., None, :] + sin[:, None] * t2[..., None, :])
    return rays / norm_last(rays)[..., None]


__all__ = ["MAX_RAYS", "cone_rays", "dot_last", "nnls", "norm_last", "supports"]
