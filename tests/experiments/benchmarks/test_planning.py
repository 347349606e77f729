"""The planning benchmark's synthetic hypothesis sets obey what real contacts guarantee."""

import jax
import numpy as np
import pytest

import blindjax.robot as robot_lib
from blindjax.loop import task_of
from blindjax.world import scenes
from experiments.benchmarks.planning import hypotheses


@pytest.mark.slow
def test_benchmark_hypotheses_hold_a_true_contact_voxel_in_the_unknown_region():
    robot = robot_lib.ur10e()
    sc = scenes.sample("pipes", jax.random.key(3), 1)
    unknown = sc.unknown_mask()
    occ = np.asarray(sc.occupancy[0])
    known = np.asarray(sc.known_occupancy[0])
    true_dist = task_of(sc, full_knowledge=True).known_dist
    data = hypotheses(sc.grid, robot, task_of(sc), true_dist, 12, jax.random.key(0))
    idx = np.asarray(data.kappa_idx[0])
    valid = np.asarray(data.kappa_valid[0])
    exact = np.asarray(data.kappa_exact[0])
    assert valid.any(axis=-1).sum() >= 2  # the scene's pipes block the straight path
    for h in range(idx.shape[0]):
        v = idx[h][valid[h]]
        if len(v) == 0:
            continue
        assert unknown[v[:, 0], v[:, 1], v[:, 2]].all()
        assert not known[v[:, 0], v[:, 1], v[:, 2]].any()
        if exact[h]:  # the touched obstacle voxel survives the known-free subtraction
            assert occ[v[:, 0], v[:, 1], v[:, 2]].any(), f"set {h} holds no occupied voxel"
