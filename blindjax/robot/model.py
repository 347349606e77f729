"""The `Robot` pytree and its UR10e instance."""

from __future__ import annotations

import functools

import jax.numpy as jnp
import numpy as np
from flax import struct

from blindjax.robot import params
from blindjax.robot.geometry import capsule_spheres, capsule_surface


@struct.dataclass(frozen=True)
class Robot:
    """A 6-DOF serial arm with DH kinematics and sphere/surface collision models.

    Fields (arrays are pytree leaves):
      dh_a, dh_d, dh_alpha: (6,) standard DH parameters.
      q_min, q_max, v_max: (6,) position limits (rad) and velocity limits (rad/s).
      capsule_link (C,) int32, capsule_p0 / capsule_p1 (C, 3), capsule_radius (C,): collision
        capsules in their link's DH frame (link 0 = static base).
      sphere_local (S, 3), sphere_radius (S,), sphere_link (S,) int32: covering spheres.
      surface_local (P, 3), surface_normal (P, 3), surface_link (P,) int32: surface samples.
      lever_arm (6,): an upper bound on the distance of any sphere point of links >= j from joint
        j's axis, over all configurations (used to bound sphere travel along an edge).
      name: static label.
    """

    dh_a: jnp.ndarray
    dh_d: jnp.ndarray
    dh_alpha: jnp.ndarray
    q_min: jnp.ndarray
    q_max: jnp.ndarray
    v_max: jnp.ndarray
    capsule_link: jnp.ndarray
    capsule_p0: jnp.ndarray
    capsule_p1: jnp.ndarray
    capsule_radius: jnp.ndarray
    sphere_local: jnp.ndarray
    sphere_radius: jnp.ndarray
    sphere_link: jnp.ndarray
    surface_local: jnp.ndarray
    surface_normal: jnp.ndarray
    surface_link: jnp.ndarray
    lever_arm: jnp.ndarray
    name: str = struct.field(pytree_node=False, default="ur10e")

    @property
    def num_spheres(self) -> int:
        return self.sphere_radius.shape[0]


def _lever_arms(dh_a, dh_d, link, local, radius) -> np.ndarray:
    """Distance bound of spheres downstream of each joint from that joint's axis.

    Joint j rotates about the z axis of DH frame j-1. Any point of link k >= j lies within
    sum_{i=j..k} (|a_i| + |d_i|) + |p_local| + radius of frame j-1's origin.
    """
    arms = np.zeros(6)
    for j in range(1, 7):
        best = 0.0
        for k, p, r in zip(link, local, radius):
            if k >= j:
                chain = sum(abs(dh_a[i - 1]) + abs(dh_d[i - 1]) for i in range(j, k + 1))
                best = max(best, chain + float(np.linalg.norm(p)) + float(r))
        arms[j - 1] = best
    return arms


@functools.lru_cache(maxsize=None)
def ur10e() -> Robot:
    """The UR10e with UR's official DH parameters and Menagerie-sized collision capsules."""
    caps = params.CAPSULES
    link = np.array([c[0] for c in caps], np.int32)
    p0 = np.array([c[1] for c in caps], np.float64)
    p1 = np.array([c[2] for c in caps], np.float64)
    rad = np.array([c[3] for c in caps], np.float64)
    s_link, s_local, s_rad = capsule_spheres(link, p0, p1, rad, params.SPHERE_EXCESS)
    f_link, f_local, f_normal = capsule_surface(link, p0, p1, rad, params.SURFACE_SPACING)
    moving = f_link > 0  # the static base never touches the world
    f32 = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    return Robot(
        dh_a=f32(params.DH_A), dh_d=f32(params.DH_D), dh_alpha=f32(params.DH_ALPHA),
        q_min=f32(params.Q_MIN), q_max=f32(params.Q_MAX), v_max=f32(params.V_MAX),
        capsule_link=jnp.asarray(link), capsule_p0=f32(p0), capsule_p1=f32(p1),
        capsule_radius=f32(rad),
        sphere_local=f32(s_local), sphere_radius=f32(s_rad), sphere_link=jnp.asarray(s_link),
        surface_local=f32(f_local[moving]), surface_normal=f32(f_normal[moving]),
        surface_link=jnp.asarray(f_link[moving]),
        lever_arm=f32(_lever_arms(params.DH_A, params.DH_D, s_link, s_local, s_rad)),
    )
