import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import ndimage

from blindjax.world import NO_OBSTACLE, VoxelGrid, distance_field, squared_index_distance


@pytest.mark.parametrize("shape,density,seed", [((17, 23, 9), 0.01, 0), ((32, 32, 32), 0.001, 1),
                                                ((8, 40, 20), 0.2, 2), ((1, 5, 64), 0.05, 3)])
def test_matches_scipy(shape, density, seed):
    rng = np.random.default_rng(seed)
    grid = VoxelGrid.create((0.0, 0.0, 0.0), shape, 0.02)
    occ = rng.random(shape) < density
    occ.flat[rng.integers(occ.size)] = True
    got = np.asarray(distance_field(grid, occ))
    ref = ndimage.distance_transform_edt(~occ) * 0.02
    assert got.dtype == np.float32
    np.testing.assert_allclose(got, ref, rtol=1e-6, atol=1e-7)
    d2 = np.asarray(squared_index_distance(jnp.asarray(occ)))
    np.testing.assert_array_equal(d2, np.round((ref / 0.02) ** 2).astype(np.int64))


def test_empty_and_full():
    grid = VoxelGrid.create((0, 0, 0), (6, 5, 4))
    assert np.all(np.asarray(distance_field(grid, np.zeros(grid.shape, bool))) == NO_OBSTACLE)
    assert np.all(np.asarray(distance_field(grid, np.ones(grid.shape, bool))) == 0.0)


def test_vmap_over_scenes():
    grid = VoxelGrid.create((0, 0, 0), (12, 10, 14), 0.05)
    occ = np.random.default_rng(5).random((3,) + grid.shape) < 0.02
    got = np.asarray(jax.jit(jax.vmap(lambda o: distance_field(grid, o)))(occ))
    for o, g in zip(occ, got):
        np.testing.assert_allclose(g, ndimage.distance_transform_edt(~o) * 0.05, rtol=1e-6)


def test_validation():
    grid = VoxelGrid.create((0, 0, 0), (6, 5, 4))
    with pytest.raises(ValueError, match=r"occupancy has shape \(6, 5, 3\) but grid"):
        distance_field(grid, np.zeros((6, 5, 3), bool))
    with pytest.raises(ValueError, match="bool"):
        distance_field(grid, np.zeros((6, 5, 4)))
    with pytest.raises(ValueError, match="vmap"):
        distance_field(grid, np.zeros((2, 6, 5, 4), bool))
