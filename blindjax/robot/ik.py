"""Batched inverse kinematics for a flange position and approach axis (damped least squares)."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from blindjax.errors import as_array
from blindjax.robot.kinematics import flange_pose, point_jacobian, small_matmul
from blindjax.robot.model import Robot


def _residual(f, target_pos, target_axis):
    """(position error, axis misalignment) of flange pose f (4, 4)."""
    return jnp.concatenate([target_pos - f[:3, 3], target_axis - f[:3, 2]])


def _spd_solve(a, b):
    """x with a x = b for a small symmetric positive definite a (n, n), b (n,): an unrolled
    Cholesky, elementwise (fuses into the surrounding kernel, unlike a batched LAPACK call)."""
    n = a.shape[-1]
    low = [[None] * n for _ in range(n)]
    for i in range(n):
        for j in range(i + 1):
            s = a[i, j] - sum((low[i][k] * low[j][k] for k in range(j)), jnp.float32(0))
            low[i][j] = jnp.sqrt(s) if i == j else s / low[j][j]
    y = [None] * n
    for i in range(n):
        y[i] = (b[i] - sum((low[i][k] * y[k] for k in range(i)), jnp.float32(0))) / low[i][i]
    x = [None] * n
    for i in reversed(range(n)):
        x[i] = (y[i] - sum((low[k][i] * x[k] for k in range(i + 1, n)), jnp.float32(0))) / low[i][i]
    return jnp.stack(x)


def _dls(robot, q0, target_pos, target_axis, iters, damping):
    """Levenberg-style iterations on the 6-vector (position error, axis misalignment)."""

    def step(q, _):
        f = flange_pose(robot, q)
        e = _residual(f, target_pos, target_axis)
        jac = point_jacobian(robot, q, 6, jnp.zeros(3))
        z = f[:3, 2]
        # The error a - z is target minus current; dz/dq = w x z = -[z]x Jw.
        skew_z = jnp.array([[0, -z[2], z[1]], [z[2], 0, -z[0]], [-z[1], z[0], 0]])
        j_axis = -small_matmul(skew_z, jac[3:])
        j = jnp.concatenate([jac[:3], 0.3 * j_axis])
        e = e.at[3:].multiply(0.3)
        jjt = small_matmul(j, j.T)
        dq = small_matmul(j.T, _spd_solve(jjt + damping * jnp.eye(6), e)[:, None])[:, 0]
        q = jnp.clip(q + dq, robot.q_min, robot.q_max)
        return q, None

    q, _ = jax.lax.scan(step, q0, None, length=iters)
    e = _residual(flange_pose(robot, q), target_pos, target_axis)
    return q, jnp.linalg.norm(e[:3]), jnp.linalg.norm(e[3:])


@functools.partial(jax.jit, static_argnames=("iters",))
def ik_candidates(robot: Robot, target_pos, target_axis, q_seeds, iters: int = 80, damping=1e-3):
    """IK from many seeds: q_seeds (..., K, 6) -> q (..., K, 6), position and axis errors (..., K).

    target_pos / target_axis: (..., 3), broadcast over the K seeds. Pure, jit/vmap-able.
    """
    fn = lambda s, p, a: _dls(robot, s, p, a, iters, damping)  # noqa: E731
    fn = jax.vmap(fn, in_axes=(0, None, None))
    for _ in range(q_seeds.ndim - 2):
        fn = jax.vmap(fn)
    return fn(q_seeds, target_pos, target_axis)


def solve_ik(robot: Robot, target_pos, target_axis, key, n_seeds: int = 32,
             pos_tol: float = 1e-3, axis_tol: float = 1e-2):
    """All converged IK solutions for one target (host wrapper with validation).

    Returns (q (K', 6) numpy, sorted by distance to the first seed-free heuristic: joint norm).
    Raises ValueError if no seed converges (the target is unreachable for the arm).
    """
    p = as_array("target_pos", target_pos, (3,))
    a = as_array("target_axis", target_axis, (3,))
    if abs(np.linalg.norm(a) - 1) > 1e-6:
        raise ValueError(f"target_axis must be a unit vector, got norm {np.linalg.norm(a):.6f}")
    lo, hi = np.asarray(robot.q_min), np.asarray(robot.q_max)
    lo, hi = np.maximum(lo, -np.pi), np.minimum(hi, np.pi)
    seeds = jax.random.uniform(key, (n_seeds, 6), minval=lo, maxval=hi)
    q, ep, ea = (np.asarray(x) for x in ik_candidates(robot, p, a, seeds))
    ok = (ep < pos_tol) & (ea < axis_tol)
    if not ok.any():
        raise ValueError(
            f"inverse kinematics found no solution for position {p.round(4).tolist()} with "
            f"approach axis {a.round(4).tolist()} from {n_seeds} seeds (best position error "
            f"{ep.min():.4f} m): the target is out of the UR10e's reach")
    q = q[ok]
    return q[np.argsort(np.linalg.norm(q, axis=1))]
