"""Would an SMPL-style workspace BFS heuristic cut the planner's expansions? (the planning issue)

    python -m experiments.bench heuristic [--domain pipes --scenes 10]

SMPL's BFS heuristic is the shortest path of the end effector from its cell to the goal's cell
through cells free of known obstacles. To keep Weighted A*'s eps bound it has to be a lower
bound of the lattice cost sum_j |dq_j|: a joint motion dq moves every robot point by at most
sum_j lever_arm_j |dq_j| <= max_j lever_arm_j * cost, so h_bfs = d_geo / max_j lever_arm_j,
with d_geo the 26-connected voxel Dijkstra distance divided by GRID_STRETCH = 1.128 (a
26-connected path is at most 12.8% longer than the straight segment it follows; around voxelized
walls the bound is approximate). A planner would use h = max(h_joint, h_bfs), so h_bfs can
only help at nodes where it exceeds h_joint; this counts them.
"""

from __future__ import annotations

from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

import blindjax.robot as robot_lib
from blindjax.loop import default_resolution
from blindjax.planning import costs
from blindjax.world import scenes as scene_lib
from experiments.runner.bench_io import write_bench

# Max ratio of a shortest 26-connected grid path to the straight segment: max over unit d with
# d1 >= d2 >= d3 >= 0 of d3*sqrt3 + (d2-d3)*sqrt2 + (d1-d2) = |(1, sqrt2-1, sqrt3-sqrt2)|.
GRID_STRETCH = float(np.sqrt(1 + (np.sqrt(2) - 1) ** 2 + (np.sqrt(3) - np.sqrt(2)) ** 2))


def voxel_graph(free: np.ndarray, voxel_size: float):
    """Sparse 26-connected graph over the voxels (flat C order) with both ends in `free`."""
    shape = free.shape
    flat = free.reshape(-1)
    idx = np.arange(flat.size).reshape(shape)
    rows, cols, w = [], [], []
    for d in np.ndindex(3, 3, 3):
        d = np.array(d) - 1
        if tuple(d) <= (0, 0, 0):  # each undirected edge once
            continue
        lo, hi = np.maximum(0, -d), np.array(shape) - np.maximum(0, d)
        a = idx[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]].ravel()
        b = a + int(d @ np.array([shape[1] * shape[2], shape[2], 1]))
        ok = flat[a] & flat[b]
        rows.append(a[ok])
        cols.append(b[ok])
        w.append(np.full(int(ok.sum()), voxel_size * float(np.linalg.norm(d))))
    n = flat.size
    return coo_matrix((np.concatenate(w), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(n, n)).tocsr()


def geodesic_lower_bound(free: np.ndarray, voxel_size: float, goal_cell) -> np.ndarray:
    """(X, Y, Z) lower bound of the free-space path length from each voxel to `goal_cell`."""
    graph = voxel_graph(free, voxel_size)
    goal = int(np.ravel_multi_index(tuple(goal_cell), free.shape))
    return (dijkstra(graph, directed=False, indices=goal) / GRID_STRETCH).reshape(free.shape)


def check(domain: str = "pipes", n_scenes: int = 6, n_nodes: int = 2000, seed: int = 3) -> dict:
    robot = robot_lib.ur10e()
    lever = float(np.max(np.asarray(robot.lever_arm)))
    sc = scene_lib.sample(domain, jax.random.key(seed), n_scenes)
    grid = sc.grid
    res = np.asarray(default_resolution(robot, grid))
    h_lattice = costs.make_heuristic(res)  # the planner's own heuristic, goal at z = 0
    at_goal = SimpleNamespace(z_offset=jnp.zeros(6, jnp.int32))

    def flange(q):
        p = robot_lib.flange_pose(robot, jnp.asarray(q, jnp.float32))[..., :3, 3]
        return np.asarray(p), grid.world_to_index(p)

    at_start, dominated, median_ratio = [], [], []
    for i in range(n_scenes):
        qs, qg = np.asarray(sc.q_start[i]), np.asarray(sc.q_goal[i])
        pg, cg = flange(qg)
        dist = geodesic_lower_bound(~np.asarray(sc.known_occupancy[i]), float(grid.voxel_size),
                                    np.asarray(cg))
        rng = np.random.default_rng(i)
        u = rng.uniform(0.0, 1.0, (n_nodes, 1))
        jitter = rng.normal(0.0, 0.3, (n_nodes, 6)) * (rng.uniform(size=(n_nodes, 1)) < 0.5)
        q = np.vstack([qs[None], (1 - u) * qs + u * qg + jitter])
        p, c = flange(q)
        d = np.linalg.norm(p - pg, axis=-1)  # outside the grid (or in a wall): straight line
        d_geo = dist[tuple(np.asarray(grid.clip(c)).T)]
        d = np.where(np.asarray(grid.contains(c)) & np.isfinite(d_geo), np.maximum(d, d_geo), d)
        h_bfs = d / lever
        z = jnp.round((q - qg) / res).astype(jnp.int32)
        h_joint = np.asarray(h_lattice(at_goal, q, z))
        ok = h_joint > 0
        at_start.append(float(h_bfs[0] / h_joint[0]))
        dominated.append(float(np.mean(h_bfs[1:] > h_joint[1:])))
        median_ratio.append(float(np.median(h_bfs[ok] / h_joint[ok])))
    return {"domain": domain, "scenes": n_scenes, "nodes_per_scene": n_nodes,
            "max_lever_arm_m": lever, "resolution_rad": res.tolist(),
            "h_bfs_over_h_joint_at_start": at_start,
            "h_bfs_over_h_joint_median": median_ratio,
            "fraction_nodes_h_bfs_above_h_joint": dominated}


def add_arguments(ap):
    ap.add_argument("--domain", default="pipes")
    ap.add_argument("--scenes", type=int, default=10)


def run(a):
    write_bench(f"heuristic_{a.domain}", check(a.domain, a.scenes))
