import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from blindjax.world import (
    BOX,
    CAPSULE,
    CYLINDER,
    Primitives,
    VoxelGrid,
    box,
    capsule,
    concat,
    cylinder,
    pad,
    rasterize,
    signed_distance,
)

GRID = VoxelGrid.create((-0.3, -0.25, -0.2), (30, 26, 22))


def _centres(grid):
    ax = [np.asarray(grid.origin[i], np.float64) + (np.arange(n) + 0.5) * grid.voxel_size
          for i, n in enumerate(grid.shape)]
    return np.stack(np.meshgrid(*ax, indexing="ij"), -1)


def ref_capsule(p, a, b, r):
    ab = b - a
    t = np.clip(((p - a) @ ab) / max(ab @ ab, 1e-300), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[..., None] * ab), axis=-1) - r


def ref_cylinder(p, a, b, r):
    mid, h = 0.5 * (a + b), 0.5 * np.linalg.norm(b - a)
    u = (b - a) / np.linalg.norm(b - a)
    s = (p - mid) @ u
    rho = np.linalg.norm(p - mid - s[..., None] * u, axis=-1)
    out = np.hypot(np.maximum(rho - r, 0.0), np.maximum(np.abs(s) - h, 0.0))
    return np.where((rho <= r) & (np.abs(s) <= h), -np.minimum(r - rho, h - np.abs(s)), out)


def ref_box(p, c, rot, half):
    local = (p - c) @ rot
    out = np.linalg.norm(local - np.clip(local, -half, half), axis=-1)
    inside = np.all(np.abs(local) <= half, axis=-1)
    return np.where(inside, -np.min(half - np.abs(local), axis=-1), out)


def _random_set(rng):
    specs, prims = [], []
    for _ in range(6):
        kind = rng.integers(3)
        if kind == BOX:
            c, rot = rng.uniform(-0.2, 0.2, 3), Rotation.random(random_state=rng).as_matrix()
            half = rng.uniform(0.0, 0.1, 3)
            prims.append(box(c, rot, half))
            specs.append((ref_box, (c, rot, half)))
        else:
            a, b = rng.uniform(-0.25, 0.25, (2, 3))
            r = rng.uniform(0.0, 0.06) if rng.random() > 0.2 else 0.005
            prims.append((capsule if kind == CAPSULE else cylinder)(a, b, r))
            specs.append((ref_capsule if kind == CAPSULE else ref_cylinder, (a, b, r)))
    return concat(*prims), specs


@pytest.mark.parametrize("seed", range(4))
def test_rasterize_matches_brute_force(seed):
    rng = np.random.default_rng(seed)
    prims, specs = _random_set(rng)
    prims = pad(prims, 8)
    p = _centres(GRID)
    ref_d = np.min([f(p, *args) for f, args in specs], axis=0)
    got = np.asarray(jax.jit(rasterize)(GRID, prims))
    ref = ref_d <= 0.01
    tie = np.abs(ref_d - 0.01) < 1e-5
    assert got.shape == GRID.shape and got.dtype == bool
    assert ref.sum() > 0
    assert np.all((got == ref) | tie)


def test_signed_distance_exact():
    rng = np.random.default_rng(7)
    prims, specs = _random_set(rng)
    p = rng.uniform(-0.35, 0.35, (400, 3))
    got = np.asarray(signed_distance(prims, p))
    for n, (f, args) in enumerate(specs):
        np.testing.assert_allclose(got[:, n], f(p, *args), atol=2e-6)


def test_thin_pipe_is_connected_line():
    occ = np.asarray(rasterize(GRID, capsule([-0.25, 0.0, 0.0], [0.25, 0.0, 0.0], 0.005)))
    xs = np.flatnonzero(occ.any(axis=(1, 2)))
    assert len(xs) == xs.max() - xs.min() + 1 and len(xs) >= 24


def test_padding_and_batching():
    rng = np.random.default_rng(3)
    sets = [pad(_random_set(rng)[0], 8) for _ in range(3)]
    stacked = jax.tree.map(lambda *x: jnp.stack(x), *sets)
    batched = np.asarray(jax.jit(jax.vmap(rasterize, in_axes=(None, 0)))(GRID, stacked))
    for s, b in zip(sets, batched):
        np.testing.assert_array_equal(b, rasterize(GRID, s))
    empty = pad(capsule([0, 0, 0], [0, 0, 0.1], 0.05), 4).replace(valid=jnp.zeros(4, bool))
    assert not np.asarray(rasterize(GRID, empty)).any()
    assert sets[0].n == 8 and np.asarray(sets[0].valid).sum() == 6


def test_fields_follow_contract():
    c = capsule([0, 0, 0], [0, 0, 0.4], 0.05)
    assert isinstance(c, Primitives) and c.kind.shape == (1,) and c.pose.shape == (1, 4, 4)
    np.testing.assert_allclose(c.size[0], [0.05, 0.2, 0.0], atol=1e-7)
    np.testing.assert_allclose(c.pose[0, :3, 3], [0, 0, 0.2], atol=1e-7)
    two = cylinder(np.zeros((2, 3)), [[0.1, 0, 0], [0, -0.2, 0]], [0.01, 0.02])
    assert two.kind.tolist() == [CYLINDER, CYLINDER]
    np.testing.assert_allclose(two.size[:, 1], [0.05, 0.1], atol=1e-7)


def test_validation_names_value():
    with pytest.raises(ValueError, match=r"capsule radius must be >= 0, got -0.1"):
        capsule([0, 0, 0], [1, 0, 0], -0.1)
    with pytest.raises(ValueError, match="half_extents must be >= 0, got -0.2"):
        box([0, 0, 0], None, [0.1, -0.2, 0.1])
    with pytest.raises(ValueError, match="not a proper rotation"):
        box([0, 0, 0], np.diag([1.0, 1.0, -1.0]), [0.1, 0.1, 0.1])
    with pytest.raises(ValueError, match="non-finite"):
        cylinder([0, 0, np.nan], [1, 0, 0], 0.1)
    with pytest.raises(ValueError, match="p0"):
        capsule([0, 0], [1, 0, 0], 0.1)
    with pytest.raises(ValueError, match="pad"):
        pad(capsule(np.zeros((3, 3)), np.ones((3, 3)), 0.1), 2)
    with pytest.raises(ValueError, match="pose"):
        rasterize(GRID, capsule([0, 0, 0], [1, 0, 0], 0.1).replace(pose=jnp.eye(4)))
