"""Batched inverse kinematics for a flange position and approach axis (damped least squares)."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from blindjax.errors import as_array
from blindjax.robot.kinematics import flange_pose, point_jacobian
from blindjax.robot.model import Robot

HI = jax.lax.Precision.HIGHEST  # TF32 (the GPU default for f32 dots) would cost millimetres


def _residual(robot, q, target_pos, target_axis):
    f = flange_pose(robot, q)
    return jnp.concatenate([target_pos - f[:3, 3], target_axis - f[:3, 2]])


def _dls(robot, q0, target_pos, target_axis, iters, damping):
    """Levenberg-style iterations on the 6-vector (position error, axis misalignment)."""

    def step(q, _):
        e = _residual(robot, q, target_pos, target_axis)
        jac = point_jacobian(robot, q, 6, jnp.zeros(3))
        f = flange_pose(robot, q)
        # The error a - z is target minus current; dz/dq = w x z = -[z]x Jw.
        z = f[:3, 2]
        skew_z = jnp.array([[0, -z[2], z[1]], [z[2], 0, -z[0]], [-z[1], z[0], 0]])
        j_axis = -jnp.matmul(skew_z, jac[3:], precision=HI)
        j = jnp.concatenate([jac[:3], 0.3 * j_axis])
        e = e.at[3:].multiply(0.3)
        jjt = jnp.matmul(j, j.T, precision=HI)
        dq = jnp.matmul(j.T, jnp.linalg.solve(jjt + damping * jnp.eye(6), e), precision=HI)
        q = jnp.clip(q + dq, robot.q_min, robot.q_max)
        return q, None

    q, _ = jax.lax.scan(step, q0, None, length=iters)
    e = _residual(robot, q, target_pos, target_axis)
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
