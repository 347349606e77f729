import jax
import jax.numpy as jnp
import numpy as np
import pytest

from blindjax.world import VoxelGrid, check_grid


def _grid(origin=(0.1, -0.3, 0.05), shape=(5, 7, 3), voxel_size=0.02):
    return VoxelGrid.create(origin, shape, voxel_size)


def test_centers_follow_contract():
    g = _grid()
    c = np.asarray(g.centers())
    assert c.shape == (5, 7, 3, 3)
    i, j, k = 2, 6, 1
    np.testing.assert_allclose(c[i, j, k], np.array([0.1, -0.3, 0.05]) + (np.array([i, j, k]) + 0.5)
                               * 0.02, atol=1e-6)


def test_world_to_index_is_nearest_lattice_centre():
    g = _grid()
    rng = np.random.default_rng(0)
    p = rng.uniform(-0.5, 0.5, (500, 3))
    idx = np.asarray(g.world_to_index(p))
    assert idx.dtype == np.int32
    lattice = np.stack(np.meshgrid(*[np.arange(-40, 40)] * 3, indexing="ij"), -1).reshape(-1, 3)
    centres = np.array([0.1, -0.3, 0.05]) + (lattice + 0.5) * 0.02
    for pi, ii in zip(p[:50], idx[:50]):
        best = lattice[np.argmin(((centres - pi) ** 2).sum(-1))]
        np.testing.assert_array_equal(ii, best)
    back = np.asarray(g.index_to_world(idx))
    assert np.all(np.abs(back - p) <= 0.01 + 1e-6)


def test_contains_clip_flat_index():
    g = _grid()
    idx = np.array([[0, 0, 0], [4, 6, 2], [5, 0, 0], [-1, 2, 2], [2, 7, 1], [1, 1, 3]])
    np.testing.assert_array_equal(np.asarray(g.contains(idx)), [1, 1, 0, 0, 0, 0])
    np.testing.assert_array_equal(np.asarray(g.clip(idx))[2:4], [[4, 0, 0], [0, 2, 2]])
    flat = np.asarray(g.flat_index(idx))
    assert flat[0] == 0 and flat[1] == np.ravel_multi_index((4, 6, 2), g.shape)
    assert np.all(flat[2:] == g.size)


def test_vmap_over_origins():
    origins = jnp.array([[0.0, 0.0, 0.0], [0.013, -0.2, 0.5]])
    base = _grid((0, 0, 0))
    grids = jax.vmap(lambda o: base.replace(origin=o))(origins)
    p = jnp.array([0.05, 0.03, 0.51])
    idx = jax.jit(jax.vmap(lambda gr: gr.world_to_index(p)))(grids)
    for o, i in zip(origins, idx):
        np.testing.assert_array_equal(i, _grid(o, base.shape).world_to_index(p))


def test_create_validates():
    with pytest.raises(ValueError, match="voxel_size"):
        VoxelGrid.create((0, 0, 0), (2, 2, 2), -0.02)
    with pytest.raises(ValueError, match="shape"):
        VoxelGrid.create((0, 0, 0), (2, 0, 2))
    with pytest.raises(ValueError, match="shape"):
        VoxelGrid.create((0, 0, 0), (2, 2))
    with pytest.raises(ValueError, match="origin"):
        VoxelGrid.create((0, np.nan, 0), (2, 2, 2))
    assert VoxelGrid.create((0, 0, 0), (2, 2, 2)).voxel_size == 0.02


def test_check_grid_names_both():
    g = _grid()
    check_grid(g, np.zeros((4, 5, 7, 3)))
    check_grid(g, _grid())
    with pytest.raises(ValueError, match=r"occ has shape \(5, 7, 4\) but grid has shape \(5, 7, 3\)"):
        check_grid(g, np.zeros((5, 7, 4)), "occ")
    with pytest.raises(ValueError, match="other.*grid"):
        check_grid(g, _grid(shape=(5, 7, 4)), "other")
    with pytest.raises(ValueError, match="origin"):
        check_grid(g, _grid(origin=(0, 0, 0)), "other")


def test_direct_constructor_converts_a_tuple_origin():
    g = VoxelGrid(origin=(0.1, -0.3, 0.05), voxel_size=0.02, shape=(5, 7, 3))
    assert isinstance(g.origin, jax.Array) and g.origin.dtype == jnp.float32
    assert g.origin.shape == (3,) and g.shape == (5, 7, 3) and g.voxel_size == 0.02
    c = np.asarray(g.centers())
    np.testing.assert_allclose(c, np.asarray(_grid().centers()), atol=0)
    # voxel (2, 6, 1): origin + (idx + 0.5) * 0.02
    np.testing.assert_allclose(c[2, 6, 1], [0.1 + 0.05, -0.3 + 0.13, 0.05 + 0.03], atol=1e-6)
    lists = VoxelGrid([0, 0, 0], 0.5, [2, 1, 1])
    assert lists.shape == (2, 1, 1)
    np.testing.assert_allclose(np.asarray(lists.centers()).reshape(-1, 3),
                               [[0.25, 0.25, 0.25], [0.75, 0.25, 0.25]])
    np.testing.assert_array_equal(
        VoxelGrid(np.array([1.0, 2.0, 3.0]), 0.1, (1, 1, 1)).origin, [1.0, 2.0, 3.0])


def test_direct_grid_through_jit_and_tree_map():
    g = VoxelGrid(origin=(0.1, -0.3, 0.05), voxel_size=0.02, shape=(5, 7, 3))
    want = np.asarray(_grid().centers())
    np.testing.assert_allclose(np.asarray(jax.jit(lambda gr: gr.centers())(g)), want, atol=0)
    shifted = jax.tree.map(lambda o: o + 1.0, g)
    assert isinstance(shifted, VoxelGrid) and shifted.shape == g.shape
    np.testing.assert_allclose(np.asarray(shifted.origin), [1.1, 0.7, 1.05], atol=1e-6)
    back = jax.jit(lambda gr: gr)(g)  # a grid out of jit
    np.testing.assert_array_equal(np.asarray(back.origin), np.asarray(g.origin))
    # placeholders JAX puts in the origin slot are left alone
    assert jax.tree.map(lambda _: None, g).origin is None
    assert jax.tree.map(lambda _: 0, g).origin == 0
    sentinel = object()
    assert jax.tree_util.tree_unflatten(jax.tree.structure(g), [sentinel]).origin is sentinel
    shapes = jax.eval_shape(lambda gr: gr, g)
    assert shapes.origin.shape == (3,) and shapes.shape == g.shape


@pytest.mark.parametrize("kwargs, field", [
    ({"origin": (0.0, 0.0)}, "origin"),
    ({"origin": (0.0, 0.0, 0.0, 0.0)}, "origin"),
    ({"origin": [[0.0, 0.0, 0.0]]}, "origin"),
    ({"origin": (0.0, np.inf, 0.0)}, "origin"),
    ({"origin": (np.nan, 0.0, 0.0)}, "origin"),
    ({"origin": ("a", 0.0, 0.0)}, "origin"),
    ({"voxel_size": 0.0}, "voxel_size"),
    ({"voxel_size": -0.02}, "voxel_size"),
    ({"voxel_size": float("nan")}, "voxel_size"),
    ({"voxel_size": "big"}, "voxel_size"),
    ({"shape": (2, 2)}, "shape"),
    ({"shape": (2, 0, 2)}, "shape"),
    ({"shape": (2, 2.5, 2)}, "shape"),
    ({"shape": 8}, "shape"),
])
def test_direct_constructor_validates(kwargs, field):
    args = {"origin": (0.0, 0.0, 0.0), "voxel_size": 0.02, "shape": (2, 2, 2), **kwargs}
    with pytest.raises(ValueError, match=field):
        VoxelGrid(**args)
