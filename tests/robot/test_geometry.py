"""Collision spheres and surface points against the capsules they model."""

import numpy as np

import blindjax.robot as R
from blindjax.robot import params

ROBOT = R.ur10e()
CAPS = [(k, np.array(a), np.array(b), r) for k, a, b, r in params.CAPSULES]


def seg_dist(p, a, b):
    ab = b - a
    t = np.clip((p - a) @ ab / max(ab @ ab, 1e-12), 0, 1)
    return np.linalg.norm(p - (a + t[..., None] * ab), axis=-1)


def random_capsule_surface(a, b, r, n, rng):
    """Uniform-ish random points on a capsule surface (cylinder + two caps), independent of ours."""
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    t = rng.uniform(-0.3, 1.3, n)
    axis = b - a
    base = a + np.clip(t, 0, 1)[:, None] * axis
    if np.linalg.norm(axis) > 0:
        w = axis / np.linalg.norm(axis)
        side = (t >= 0) & (t <= 1)
        d[side] -= (d[side] @ w)[:, None] * w  # radial direction on the cylinder
        d[side] /= np.linalg.norm(d[side], axis=1, keepdims=True)
    return base + r * d


def test_every_capsule_surface_point_is_inside_the_spheres():
    rng = np.random.default_rng(1)
    c = np.asarray(ROBOT.sphere_local, np.float64)
    rad = np.asarray(ROBOT.sphere_radius, np.float64)
    link = np.asarray(ROBOT.sphere_link)
    for k, a, b, r in CAPS:
        pts = random_capsule_surface(a, b, r, 4000, rng)
        m = link == k
        depth = np.min(np.linalg.norm(pts[:, None] - c[m][None], axis=-1) - rad[m][None], axis=1)
        assert depth.max() <= 1e-6, (k, depth.max())


def test_sphere_excess_is_at_most_one_centimetre():
    c = np.asarray(ROBOT.sphere_local, np.float64)
    rad = np.asarray(ROBOT.sphere_radius, np.float64)
    for s, k in enumerate(np.asarray(ROBOT.sphere_link)):
        # the sphere lies within distance r + 1 cm of some capsule of its link
        best = min(seg_dist(c[s], a, b) + rad[s] - r for kk, a, b, r in CAPS if kk == k)
        assert best <= 0.01 + 1e-9


def test_surface_points_lie_on_the_outer_surface_with_outward_normals():
    p = np.asarray(ROBOT.surface_local, np.float64)
    n = np.asarray(ROBOT.surface_normal, np.float64)
    link = np.asarray(ROBOT.surface_link)
    assert len(p) >= 2000
    assert set(np.unique(link)) == {1, 2, 3, 4, 5, 6}
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1, atol=1e-5)
    for i in range(len(p)):
        own = [(a, b, r) for k, a, b, r in CAPS if k == link[i]]
        gaps = [seg_dist(p[i], a, b) - r for a, b, r in own]
        assert min(abs(g) for g in gaps) < 1e-5  # on some capsule of its link
        assert min(gaps) > -1e-5  # and inside none of them
        # stepping along the normal leaves the link
        out = p[i] + 0.005 * n[i]
        assert min(seg_dist(out, a, b) - r for a, b, r in own) > 0


def test_world_surface_points_move_with_the_links():
    q = np.array([0.3, -1.0, 1.2, -0.5, 0.7, 0.2])
    pts, nrm = R.surface_points(ROBOT, q)
    frames = np.asarray(R.link_frames(ROBOT, q))
    i = 123
    k = int(ROBOT.surface_link[i])
    want = frames[k, :3, :3] @ np.asarray(ROBOT.surface_local[i]) + frames[k, :3, 3]
    np.testing.assert_allclose(np.asarray(pts)[i], want, atol=1e-6)
    np.testing.assert_allclose(np.asarray(nrm)[i], frames[k, :3, :3] @ np.asarray(ROBOT.surface_normal[i]), atol=1e-6)
