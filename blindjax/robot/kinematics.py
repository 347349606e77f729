"""Forward kinematics and point Jacobians from standard DH parameters, batched over q."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from blindjax.errors import as_array
from blindjax.robot.model import Robot


def dh_transform(a, d, alpha, theta):
    """Rz(theta) Tz(d) Tx(a) Rx(alpha) as (..., 4, 4)."""
    ct, st = jnp.cos(theta), jnp.sin(theta)
    ca, sa = jnp.cos(alpha) * jnp.ones_like(theta), jnp.sin(alpha) * jnp.ones_like(theta)
    zero, one = jnp.zeros_like(theta), jnp.ones_like(theta)
    a = a * one
    d = d * one
    rows = [
        [ct, -st * ca, st * sa, a * ct],
        [st, ct * ca, -ct * sa, a * st],
        [zero, sa, ca, d],
        [zero, zero, zero, one],
    ]
    return jnp.stack([jnp.stack(r, axis=-1) for r in rows], axis=-2)


def small_matmul(a, b):
    """(..., n, k) @ (..., k, m) of tiny matrices as broadcast multiply-adds: XLA fuses these
    (exact f32, no TF32), whereas a batched dot is several times slower on CPU and one library
    call per product on a GPU."""
    return jnp.sum(a[..., :, :, None] * b[..., None, :, :], axis=-2)


def link_frames(robot: Robot, q) -> jnp.ndarray:
    """World poses of DH frames 0..6, (..., 7, 4, 4); frame 0 is the base (identity)."""
    q = jnp.asarray(q)
    local = dh_transform(robot.dh_a, robot.dh_d, robot.dh_alpha, q)  # (..., 6, 4, 4)
    eye = jnp.broadcast_to(jnp.eye(4, dtype=local.dtype), q.shape[:-1] + (4, 4))
    frames = [eye, local[..., 0, :, :]]
    for i in range(1, 6):
        frames.append(small_matmul(frames[-1], local[..., i, :, :]))
    return jnp.stack(frames, axis=-3)


def flange_pose(robot: Robot, q) -> jnp.ndarray:
    """Pose of DH frame 6 (the tool flange) in the base frame, (..., 4, 4)."""
    return link_frames(robot, q)[..., 6, :, :]


def transform_points(frames, link, p_local):
    """World coordinates of points fixed in links: frames (..., 7, 4, 4), link (N,), p (N, 3).

    With a concrete `link` (the usual case: the robot is closed over) the points are grouped by
    link statically, which avoids gathering one 4x4 frame per point.
    """
    try:
        links = np.asarray(link)
    except jax.errors.TracerArrayConversionError:
        t = jnp.take(frames, link, axis=-3)  # (..., N, 4, 4)
        return jnp.sum(t[..., :3, :3] * p_local[:, None, :], axis=-1) + t[..., :3, 3]
    order = np.argsort(links, kind="stable")
    if np.any(np.diff(links) < 0):  # not grouped: transform in sorted order, then restore
        inverse = np.argsort(order)
        return transform_points(frames, links[order], jnp.asarray(p_local)[order])[..., inverse, :]
    out = []
    for k in np.unique(links):
        sel = np.nonzero(links == k)[0]
        f = frames[..., int(k), :, :]
        p = jnp.asarray(p_local)[sel[0]:sel[-1] + 1]
        out.append(jnp.sum(f[..., None, :3, :3] * p[:, None, :], axis=-1) + f[..., None, :3, 3])
    return jnp.concatenate(out, axis=-2)


def point_jacobian(robot: Robot, q, link, p_local) -> jnp.ndarray:
    """Geometric Jacobian (..., 6, 6) of a point fixed in DH frame `link` (rows: linear, angular).

    Column j (joint j+1 rotates about z of frame j): [z_j x (p - o_j); z_j] if j < link, else 0.
    `link` is an int (or int array broadcasting with q's batch) and `p_local` (..., 3).
    """
    frames = link_frames(robot, q)
    link = jnp.asarray(link)
    tl = jnp.take_along_axis(
        frames, jnp.broadcast_to(link, frames.shape[:-3])[..., None, None, None], axis=-3
    )[..., 0, :, :]
    p = jnp.einsum("...ij,...j->...i", tl[..., :3, :3], jnp.asarray(p_local),
                   precision="highest") + tl[..., :3, 3]
    z = frames[..., :6, :3, 2]  # (..., 6, 3)
    o = frames[..., :6, :3, 3]
    lin = jnp.cross(z, p[..., None, :] - o)
    active = (jnp.arange(6) < link[..., None])[..., None]
    lin = jnp.where(active, lin, 0.0)
    ang = jnp.where(active, z, 0.0)
    return jnp.concatenate([jnp.swapaxes(lin, -1, -2), jnp.swapaxes(ang, -1, -2)], axis=-2)


def link_spheres(robot: Robot, q) -> jnp.ndarray:
    """World collision spheres (..., S, 4): centre xyz and radius."""
    frames = link_frames(robot, q)
    c = transform_points(frames, robot.sphere_link, robot.sphere_local)
    r = jnp.broadcast_to(robot.sphere_radius, c.shape[:-1])
    return jnp.concatenate([c, r[..., None]], axis=-1)


def surface_points(robot: Robot, q):
    """World surface samples and outward normals, each (..., P, 3)."""
    frames = link_frames(robot, q)
    p = transform_points(frames, robot.surface_link, robot.surface_local)
    rot = jnp.take(frames, robot.surface_link, axis=-3)[..., :3, :3]
    n = jnp.einsum("...nij,nj->...ni", rot, robot.surface_normal, precision="highest")
    return p, n


def check_q(robot: Robot, q, name: str = "q") -> np.ndarray:
    """Validate joint angles at an API boundary; returns them as float64 numpy.

    Raises ValueError for a wrong trailing shape, NaN/inf, or a value outside the joint limits
    (naming the joint, the value and the limits). Never clips.
    """
    arr = as_array(name, q, (6,))
    lo, hi = np.asarray(robot.q_min, np.float64), np.asarray(robot.q_max, np.float64)
    bad = (arr < lo - 1e-6) | (arr > hi + 1e-6)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        j = idx[-1]
        raise ValueError(
            f"{name}[{', '.join(map(str, idx))}] = {arr[idx]:.4f} rad is outside joint {j + 1}'s "
            f"limits [{lo[j]:.4f}, {hi[j]:.4f}]")
    return arr


link_frames_jit = jax.jit(link_frames)
