"""The MJX scene occupies what the voxel scene occupies: on sampled configurations MJX's
contacts (robot capsules vs the slot geoms: a box, a capsule, a cylinder) against the voxel
collision rule of the planner and the geometric backend (`spheres_hit` on the distance field of
`rasterize`), and against exact clearances (each robot capsule's axis sampled every 2 mm
against the primitives' signed distances, numpy)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from mujoco import mjx

import blindjax.robot as R
from blindjax import world as W
from blindjax.sim.mjx_scene import (
    PARK,
    SlotCounts,
    quat_of,
    robot_contact,
    scene_geoms,
    scene_mjmodel,
    with_scene,
)

ROBOT = R.ur10e()
GRID = W.VoxelGrid.create([0.2, -0.64, -0.6], (48, 64, 48))
SLOTS = SlotCounts(box=2, capsule=2, cylinder=2)

# Tolerance of the voxel rule: an obstacle voxel's centre lies within half a voxel (1 cm) of
# the obstacle; a robot sphere (≤ 8 mm over its capsule) hits it when the centre is within
# r + |c − g| (≤ √3/2 voxel = 1.73 cm) + the swept margin (5 mm). So a voxel hit means a capsule
# clearance below 1 + 1.73 + 0.5 + 0.8 = 4.0 cm; and the voxel rule never misses a touch.
VOXEL_TOL = 0.041
MJX_TOL = 0.002  # MJX's convex (capsule–box) and SDF (capsule–cylinder) contacts: ±2 mm


def scene():
    return W.concat(
        W.box([0.7, 0.0, -0.3], None, [0.2, 0.3, 0.01]),           # a board under the flange
        W.capsule([0.7, -0.4, -0.1], [0.7, 0.4, -0.1], 0.02),      # a pipe across its way
        W.cylinder([0.6, 0.18, -0.29], [0.6, 0.18, 0.0], 0.04),    # a bottle on the board
    )


def exact_clearance(prims, q):
    """min over the robot's moving capsules of (signed distance of the axis) − radius (numpy)."""
    frames = np.asarray(R.link_frames(ROBOT, q), np.float64)
    best = np.inf
    for link, p0, p1, r in zip(*(np.asarray(a, np.float64) for a in (
            ROBOT.capsule_link, ROBOT.capsule_p0, ROBOT.capsule_p1, ROBOT.capsule_radius))):
        if link == 0:
            continue
        n = max(2, int(np.linalg.norm(p1 - p0) / 0.002) + 1)
        axis = p0 + np.linspace(0, 1, n)[:, None] * (p1 - p0)
        f = frames[int(link)]
        pts = axis @ f[:3, :3].T + f[:3, 3]
        sd = np.asarray(W.signed_distance(prims, jnp.asarray(pts, jnp.float32)), np.float64)
        best = min(best, float(sd.min()) - r)
    return best


def test_scene_geoms_fill_slots_by_kind_and_park_the_rest():
    prims = scene()
    g = scene_geoms(jax.tree.map(lambda x: x[None], prims), SLOTS)
    pos = np.asarray(g.pos[0])
    np.testing.assert_allclose(pos[0], [0.7, 0.0, -0.3], atol=1e-6)   # box slot 0
    np.testing.assert_allclose(pos[2], [0.7, 0.0, -0.1], atol=1e-6)   # capsule slot 0
    np.testing.assert_allclose(pos[4], [0.6, 0.18, -0.145], atol=1e-6)  # cylinder slot 0
    assert np.all(pos[[1, 3, 5]] == PARK)
    np.testing.assert_allclose(np.asarray(g.size[0, 2, :2]), [0.02, 0.4], atol=1e-6)
    # quaternions: MuJoCo's of the primitives' rotations (a y-axis capsule: z -> y)
    q = quat_of(np.asarray(prims.pose[1, :3, :3]))
    np.testing.assert_allclose(np.asarray(g.quat[0, 2]), q, atol=1e-6)


@pytest.mark.slow
def test_mjx_contacts_agree_with_the_voxel_occupancy_on_sampled_configurations():
    prims = scene()
    mj, layout = scene_mjmodel(ROBOT, SLOTS)
    model = with_scene(mjx.put_model(mj), layout,
                       jax.tree.map(lambda x: x[0],
                                    scene_geoms(jax.tree.map(lambda x: x[None], prims), SLOTS)))

    @jax.jit
    @jax.vmap
    def touching(q):
        d = mjx.make_data(model).replace(qpos=q)
        d = mjx.collision(model, mjx.kinematics(model, d))
        return robot_contact(layout, d).touching

    # configurations along the flange's +x sweep of tests/sim/test_geometric.py, perturbed
    q_a = R.solve_ik(ROBOT, [0.45, 0.0, -0.1], [1, 0, 0], jax.random.key(0))[0]
    q_b = R.solve_ik(ROBOT, [0.9, 0.0, -0.15], [1, 0, 0], jax.random.key(1), n_seeds=64)
    q_b = q_b[np.argmin(np.linalg.norm(q_b - q_a, axis=1))]
    rng = np.random.default_rng(0)
    t = rng.uniform(0, 1, (160, 1))
    qs = (1 - t) * q_a + t * q_b + rng.uniform(-0.12, 0.12, (160, 6))
    qs = jnp.asarray(qs, jnp.float32)
    mjx_hit = np.asarray(touching(qs))
    dist = W.distance_field(GRID, W.rasterize(GRID, prims))
    spheres = R.link_spheres(ROBOT, qs)
    voxel_hit = np.asarray(jnp.any(W.spheres_hit(GRID, dist, spheres, W.swept_margin(GRID)), -1))
    clearance = np.array([exact_clearance(prims, q) for q in np.asarray(qs)])
    assert 20 < mjx_hit.sum() < 140  # both outcomes are sampled
    # MJX touches exactly where the capsules meet the primitives (outside ±2 mm)
    sure = np.abs(clearance) > MJX_TOL
    np.testing.assert_array_equal(mjx_hit[sure], clearance[sure] < 0)
    # the voxel model is conservative: it never misses an MJX contact, and it hits only within
    # VOXEL_TOL of one
    assert np.all(voxel_hit[mjx_hit])
    assert np.all(clearance[voxel_hit] < VOXEL_TOL), clearance[voxel_hit].max()
    print(f"MJX hits {mjx_hit.sum()}, voxel hits {voxel_hit.sum()} of {len(qs)}; largest clearance "
          f"of a voxel hit {clearance[voxel_hit].max():.4f} m")
