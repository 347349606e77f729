"""The plan–execute loop on hand-built scenes: outcomes, bookkeeping, batching, determinism."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import blindjax.robot as R
from blindjax import sim
from blindjax import world as W
from blindjax.contact import CPFLocalizer, OracleLocalizer
from blindjax.loop import Loop, LoopConfig, Task, running_lanes
from blindjax.occupancy.partial_map import contact_marks, partial_map
from blindjax.planning import search
from blindjax.planning.chs import CHSConfig
from blindjax.planning.lattice import action_delta
from blindjax.planning.search import SearchSettings
from blindjax.sim.geometric import GeometricWorld
from blindjax.stages import PLANNERS
from experiments.runner.compiling import CompileLog

ROBOT = R.ur10e()
GRID = W.VoxelGrid.create([0.2, -0.64, -0.6], (40, 64, 40))
OFFSET, SHAPE = (12, 12, 10), (24, 40, 24)


def nearest(sols, ref):
    return sols[np.argmin(np.abs(sols - ref).sum(1))]


def build_task():
    q_start = R.solve_ik(ROBOT, [0.45, 0.0, -0.12], [1, 0, 0], jax.random.key(0))
    q_start = nearest(q_start, np.array([np.pi, -1.0, 2.0, -1.0, -1.57, 0.0]))
    q_goal = nearest(R.solve_ik(ROBOT, [0.78, 0.0, -0.12], [1, 0, 0], jax.random.key(1), n_seeds=64),
                     q_start)
    unknown = np.zeros(GRID.shape, bool)
    unknown[tuple(slice(o, o + n) for o, n in zip(OFFSET, SHAPE))] = True
    # a short pipe where the straight joint-space path passes, clear of the start and the goal
    mid = np.asarray(R.link_spheres(ROBOT, 0.5 * (q_start + q_goal)))
    ends = np.concatenate([np.asarray(R.link_spheres(ROBOT, q)) for q in (q_start, q_goal)])
    gap = np.min(np.linalg.norm(mid[:, None, :3] - ends[None, :, :3], axis=-1) - ends[None, :, 3],
                 axis=1)
    lo = np.asarray(GRID.origin) + (np.array(OFFSET) + 2) * GRID.voxel_size  # inside the unknown
    hi = np.asarray(GRID.origin) + (np.array(OFFSET) + np.array(SHAPE) - 2) * GRID.voxel_size
    inside = np.all((mid[:, :3] > lo) & (mid[:, :3] < hi), axis=1)
    c = mid[np.argmax(np.where(inside, gap, -1)), :3]
    pipe = np.asarray(W.rasterize(GRID, W.capsule(c - [0, 0.04, 0], c + [0, 0.04, 0], 0.015)))
    blocked = np.asarray(W.rasterize(GRID, W.capsule([0.78, -0.5, -0.12], [0.78, 0.5, -0.12], 0.03)))
    occ = np.stack([pipe, np.zeros_like(pipe), blocked])
    edt = jax.vmap(lambda o: W.distance_field(GRID, o))
    known = occ & ~unknown  # everything outside the unknown region is known
    dist = edt(jnp.asarray(occ))
    margin = W.swept_margin(GRID)
    for i, q in enumerate((q_start, q_goal)):
        spheres = R.link_spheres(ROBOT, q)
        hits = jax.vmap(lambda d, s=spheres: W.spheres_hit(GRID, d, s, margin))(dist)
        clear = ~np.asarray(hits).any(-1)
        assert clear[0] and clear[1] and (i == 0 or not clear[2]), (i, clear)  # 2: goal blocked
    task = Task(known_dist=edt(jnp.asarray(known)), unknown=jnp.asarray(unknown),
                q_start=jnp.asarray(np.stack([q_start] * 3), jnp.float32),
                q_goal=jnp.asarray(np.stack([q_goal] * 3), jnp.float32))
    return task, GeometricWorld(true_dist=dist)


@pytest.fixture(scope="module")
def task():
    return build_task()


def make_loop(planner="chs", max_iters=6, mesh=None, predictor=None, backend=None,
              planner_config=None, **loop_kw):
    loop_kw = {"plan_timeout_s": 120.0, "contact_mark": "snapped", **loop_kw}
    search_kw = {"eps": 3.0, "capacity": 2 ** 15}
    for key, field in (("plan_timeout_s", "timeout_s"), ("plan_max_expansions", "max_expansions")):
        if key in loop_kw:
            search_kw[field] = loop_kw.pop(key)
    cfg = LoopConfig(max_iters=max_iters, search=SearchSettings(**search_kw), **loop_kw)
    executor = sim.GeometricBackend(GRID, ROBOT, backend or sim.GeometricConfig())
    return Loop(GRID, ROBOT, cfg, OFFSET, SHAPE, planner=PLANNERS.make(planner, GRID, ROBOT, config=planner_config),
                executor=executor, localizer=OracleLocalizer(GRID, ROBOT), predictor=predictor,
                mesh=mesh)


def sub(task, idx):
    """Scenes idx of a (task, world) pair."""
    return jax.tree.map(lambda x: x[idx] if x.ndim and x.shape[0] == 3 else x, task)


@pytest.fixture(scope="module")
def chs_run_compiles(task):
    """(metrics, belief, progress calls) of CHS on the three scenes, and the compile log."""
    calls = []
    with CompileLog() as log:
        m, belief = make_loop("chs").run(*task, np.array([7, 8, 9]), return_belief=True,
                                         progress=lambda it, st: calls.append((it, dict(st))))
    return (m, belief, calls), log.summary()


@pytest.fixture(scope="module")
def chs_run_progress(chs_run_compiles):
    return chs_run_compiles[0]


@pytest.fixture(scope="module")
def chs_run(chs_run_progress):
    return chs_run_progress[0]


def test_outcomes_and_bookkeeping(chs_run):
    m = chs_run
    # scene 0: a short pipe across the straight way -> contact(s), then success around it
    assert m["success"][0] and m["failure"][0] == ""
    assert m["num_contacts"][0] >= 1 and m["num_iters"][0] == m["num_contacts"][0] + 1
    # scene 1: nothing in the way -> one iteration, no contact
    assert m["success"][1] and m["num_iters"][1] == 1 and m["num_contacts"][1] == 0
    # scene 2: an unknown obstacle sits on the goal -> never succeeds; ends at the iteration
    # limit, with no path proven, or with the node table full (the 120 s limit cannot bind)
    assert not m["success"][2] and m["failure"][2] in ("max_iters", "no_path", "plan_capacity")
    np.testing.assert_allclose(m["total_s"],
                               m["plan_s"] + m["exec_s"] + m["pred_s"] + m["contact_s"])
    assert np.all(m["exec_s"] > 0) and np.all(m["plan_s"] > 0) and np.all(m["expansions"] > 0)
    assert np.all(m["plan_wall_s"] >= m["plan_s"])  # the batched call's wall time vs its share
    assert np.all(m["pred_s"] >= 0)
    # the localizer's time goes only to scenes with a contact (scene 1 had none)
    assert m["contact_s"][0] > 0 and m["contact_s"][1] == 0


def test_a_trials_plans_compile_once_whatever_its_hypothesis_sets(chs_run_compiles):
    """Every plan of a batch has one shape: the search compiles once for the whole trial,
    however many hypothesis sets the contacts add (it compiled once per power of two)."""
    (m, _, calls), compiles = chs_run_compiles
    assert m["num_contacts"][0] >= 1 and len(calls) >= 2
    assert compiles["functions"]["_run_chunk_split"]["n"] == 1, compiles["functions"]


def test_batch_of_one_gives_the_same_outcome(task, chs_run):
    one = make_loop("chs").run(*sub(task, slice(0, 1)), np.array([7]))
    for k in ("success", "num_iters", "num_contacts", "expansions", "failure"):
        assert one[k][0] == chs_run[k][0], k
    np.testing.assert_allclose(one["path_length"][0], chs_run["path_length"][0], rtol=1e-5)
    np.testing.assert_allclose(one["exec_s"][0], chs_run["exec_s"][0], rtol=1e-5)


def test_a_planner_that_cannot_succeed_stops_at_max_iters(task):
    m = make_loop("cmax", max_iters=1).run(*sub(task, slice(2, 3)), np.array([9]))
    assert not m["success"][0]
    assert m["failure"][0] == "max_iters" and m["num_iters"][0] == 1
    assert m["num_contacts"][0] == 1


SHARDED_CHECK = """
import json, sys
import jax, numpy as np
sys.path.insert(0, {tests!r})
from test_loop import build_task, make_loop, sub
from blindjax.loop import scene_mesh
assert jax.device_count() == 4, jax.devices()
task, world = sub(build_task(), slice(0, 2))
m, belief = make_loop("chs", mesh=scene_mesh()).run(task, world, np.array([7, 8]),
                                                    return_belief=True)
out = {{k: np.asarray(v).tolist() for k, v in m.items()}}
out["z"] = np.asarray(belief.z).tolist()
out["n_kappa"] = np.asarray(belief.n_kappa).tolist()
out["sharded"] = len(belief.z.sharding.device_set)
print("RESULT" + json.dumps(out))
"""
TIMING = ("plan_s", "plan_wall_s", "pred_s", "contact_s", "total_s")


@pytest.mark.slow
def test_scenes_split_across_four_devices_give_the_same_trials(chs_run_progress):
    """Scenes 0 and 1 on 4 (host) devices: padded to 4, split one per device, the same
    per-scene outcome as this process's single-device run of all three (a fresh process: the
    device count is fixed at jax's start). The goal-blocked scene 2 is left out: it only adds
    iterations to the same code path."""
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=4",
               JAX_PLATFORMS="cpu")
    code = SHARDED_CHECK.format(tests=str(Path(__file__).parent))
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                          timeout=1200)
    assert proc.returncode == 0, proc.stderr[-3000:]
    sharded = json.loads(proc.stdout.split("RESULT", 1)[1])
    m, belief, _ = chs_run_progress
    plain = {k: np.asarray(v)[:2].tolist() for k, v in m.items()}
    plain["z"] = np.asarray(belief.z)[:2].tolist()
    plain["n_kappa"] = np.asarray(belief.n_kappa)[:2].tolist()
    assert len(belief.z.sharding.device_set) == 1 and sharded.pop("sharded") == 4
    assert plain["success"] == [True, True]
    assert plain["num_contacts"][0] >= 1  # scene 0 is not trivial: it replans around a contact
    assert set(sharded) == set(plain)
    for k in plain:
        if k in TIMING:
            continue
        if k in ("exec_s", "path_length"):
            np.testing.assert_allclose(sharded[k], plain[k], rtol=1e-6, err_msg=k)
        else:
            assert sharded[k] == plain[k], k


def test_progress_reports_every_iteration(chs_run_progress):
    m, _, calls = chs_run_progress
    assert [it for it, _ in calls] == list(range(int(m["num_iters"].max())))
    assert calls[0][1]["active"] == 3 and calls[0][1]["plan_failed"] == 0
    assert all(st["plan_s"] > 0 and st["iter_s"] >= st["plan_s"] for _, st in calls)
    stages = ("pred_s", "plan_s", "exec_s", "localize_s", "update_s")
    assert all(sum(st[k] for k in stages) <= st["iter_s"] and st["levels_s"] <= st["plan_s"]
               for _, st in calls)


def test_progress_counts_trials_as_they_end(chs_run_progress):
    """After iteration it, the trials that ended are those the metrics say took <= it + 1
    iterations (one still running at the iteration cap has not ended yet)."""
    m, _, calls = chs_run_progress
    capped = np.asarray(m["failure"]) == "max_iters"
    for it, st in calls:
        assert st["ended"] == int(((m["num_iters"] <= it + 1) & ~capped).sum()), it
    assert calls[-1][1]["ended"] == int((~capped).sum())


def robot_voxels_brute(q) -> np.ndarray:
    """The voxelization rule by brute force over every voxel centre (numpy): v is covered by
    sphere (c, r) when |v - c| <= r + |c - centre(voxel of c)| + margin."""
    s = np.asarray(R.link_spheres(ROBOT, q), np.float64)
    centres = np.asarray(GRID.centers(), np.float64).reshape(-1, 3)
    vs = GRID.voxel_size
    own = np.asarray(GRID.origin) + (np.floor((s[:, :3] - np.asarray(GRID.origin)) / vs) + 0.5) * vs
    reach = s[:, 3] + np.linalg.norm(s[:, :3] - own, axis=-1) + W.swept_margin(GRID)
    d = np.linalg.norm(centres[:, None] - s[None, :, :3], axis=-1)
    return np.any(d <= reach + 1e-6, axis=-1).reshape(GRID.shape)


def test_wunknown_contacts_never_mark_where_the_robot_stands(task):
    """Ŵ marks a contact in what the robot newly covered at q_col, never a voxel of the robot
    at the configuration it retracted to (that would prune every edge leaving it)."""
    loop = make_loop("wunknown", max_iters=2)
    t, w = sub(task, slice(0, 1))
    m, belief = loop.run(t, w, np.array([7]), return_belief=True)
    assert m["num_contacts"][0] >= 1
    marked = np.argwhere(np.asarray(belief.contact[0]))
    assert len(marked) == m["num_contacts"][0]
    q_now = np.asarray(t.q_goal[0]) + np.asarray(belief.z[0]) * loop.resolution
    here = robot_voxels_brute(q_now)
    assert not here[tuple(marked.T)].any()
    # and some edge leaves the robot's configuration (the regression: all 12 were pruned)
    belief = loop.with_levels(loop.predict(belief, t.unknown, jax.random.split(jax.random.key(0), 1)))
    data = jax.tree.map(lambda x: x[0], belief.data).replace(z_offset=belief.z[0])
    q_from = jnp.broadcast_to(jnp.asarray(q_now, jnp.float32), (12, 6))
    q_to = q_from + jnp.asarray(action_delta(6) * loop.resolution, jnp.float32)
    cost = loop.edge_cost(data, q_from, q_to, jnp.zeros((12, 6), jnp.int32), jnp.arange(12))
    assert np.isfinite(np.asarray(cost)).any()


@pytest.mark.slow  # 58 s: its own compile of the loop with another planner
def test_freespace_replans_around_the_voxels_its_contacts_marked(task):
    """The free-space assumption (a planner that is one file plus its registration): scene 1,
    nothing in the way, in one iteration; scene 0 around its pipe, each contact marking the
    voxels that then prune (every contact left a mark), replanning until the goal."""
    m, belief = make_loop("freespace").run(*sub(task, slice(0, 2)), np.array([7, 8]),
                                           return_belief=True)
    assert m["success"].all() and m["failure"].tolist() == ["", ""]
    assert m["num_contacts"][0] >= 1 and m["num_iters"][0] == m["num_contacts"][0] + 1
    assert m["num_marked"][0] == m["num_contacts"][0]
    assert np.asarray(belief.contact[0]).any() and not np.asarray(belief.contact[1]).any()
    assert m["num_iters"][1] == 1 and m["num_contacts"][1] == 0


def test_partial_map_free_beats_an_earlier_contact():
    free = jnp.array([True, False, True, False])
    contact = jnp.array([True, True, False, False])
    w = partial_map(free, contact, jnp.array([True, True, True, False]))
    np.testing.assert_array_equal(np.asarray(w), [0.0, 1.0, 0.0, 0.0])
    w = partial_map(jnp.zeros(4, bool), jnp.zeros(4, bool), jnp.ones(4, bool))
    np.testing.assert_array_equal(np.asarray(w), [0.5] * 4)


class ConstantPredictor:
    """A predictor that believes every unknown voxel occupied with probability `value` (or
    returns whatever `out` makes of the maps): checks the protocol, not a model."""

    name = "constant"
    informative = True

    def __init__(self, value=0.9, out=None):
        self.value, self.out = value, out

    def __call__(self, maps, keys):
        assert keys.shape == maps.shape[:1]  # one key per scene
        return self.out(maps) if self.out else jnp.full_like(maps, self.value)


def test_known_voxels_are_reimposed_after_prediction(task):
    t, _ = task
    loop = make_loop("chs", predictor=ConstantPredictor(0.9))
    assert loop.uses_estimate  # an informative predictor turns beta on for CHS
    belief = loop.init_belief(t)
    unknown = np.asarray(t.unknown)
    free = np.zeros((3,) + GRID.shape, bool)
    free[:, 20:24, 30:34, 15:18] = True  # inside the unknown region
    contact = np.zeros_like(free)
    contact[:, 25, 31, 16] = True
    contact[:, 21, 31, 16] = True  # free and contact: free wins
    belief = belief.replace(free=jnp.asarray(free), contact=jnp.asarray(contact))
    w = np.asarray(loop.predict(belief, t.unknown, jax.random.split(jax.random.key(0), 3)).estimate)
    want = np.where(unknown, 0.9, 0.0)[None].repeat(3, 0)
    want[contact] = 1.0
    want[free] = 0.0
    np.testing.assert_allclose(w, want, atol=1e-7)
    assert not make_loop("chs").uses_estimate and make_loop("wunknown").uses_estimate


class KeyedNoise:
    """An informative, keyed predictor (each unknown voxel 0.9 x its scene key's uniform draw)
    that records the batch it is handed; `running_only` as declared."""

    name = "keyed-noise"
    informative = True

    def __init__(self, running_only):
        self.running_only, self.sizes = running_only, []

    def __call__(self, maps, keys):
        self.sizes.append(maps.shape[0])
        noise = jax.vmap(lambda k: jax.random.uniform(k, maps.shape[1:]))(keys)
        return jnp.where(maps == 0.5, 0.9 * noise, maps)


def test_a_running_only_predictor_sees_the_running_scenes_and_changes_no_trial(task):
    """Handed the running scenes only (gathered to a power-of-two batch), a keyed predictor
    gives every trial what it gives on the whole batch: each scene keeps its own key."""
    seeds = np.array([7, 8, 9])
    runs = {}
    for running_only in (True, False):
        pred = KeyedNoise(running_only)
        # The gather needs scenes that end at different iterations: at beta 1 scene 1 ends
        # first (at the default, 3, the three end together).
        loop = make_loop("chs", max_iters=3, predictor=pred, planner_config=CHSConfig(beta=1.0))
        m, belief = loop.run(*task, seeds, return_belief=True)
        runs[running_only] = (m, belief, pred.sizes)
    (packed, pb, sizes), (whole, wb, whole_sizes) = runs[True], runs[False]
    assert set(whole_sizes) == {3}
    assert 2 in sizes and max(sizes) == 3, sizes  # scene 1 ends first; 2 then run
    for k in ("success", "num_iters", "num_contacts", "expansions", "failure"):
        np.testing.assert_array_equal(packed[k], whole[k], err_msg=k)
    np.testing.assert_allclose(packed["path_length"], whole["path_length"], rtol=1e-6)
    last = int(np.argmax(packed["num_iters"]))  # running to the end: predicted alike throughout
    np.testing.assert_array_equal(np.asarray(pb.estimate[last]), np.asarray(wb.estimate[last]))


@pytest.mark.parametrize("lanes, multiple, want", [
    ([1, 1, 1, 1, 1, 0, 0, 0], 1, [0, 1, 2, 3, 4, 0, 0, 0]),  # 5 -> 8, the whole batch
    ([0, 1, 0, 0, 0, 0, 0, 0], 1, [1]),
    ([0, 1, 0, 0, 0, 0, 0, 0], 2, [1, 1]),  # at least one lane a device
    ([0, 0, 1, 0, 1, 1, 0, 0, 0, 0], 1, [2, 4, 5, 2]),  # 3 -> 4
])
def test_running_lanes_pad_to_a_power_of_two(lanes, multiple, want):
    idx, n = running_lanes(np.array(lanes, bool), multiple)
    np.testing.assert_array_equal(idx, want)
    assert n == sum(lanes)


def test_running_lanes_of_a_large_batch_stay_within_it():
    active = np.zeros(100, bool)
    for n, size in ((37, 64), (64, 64), (65, 100), (1, 4)):
        active[:] = False
        active[:n] = True
        idx, got = running_lanes(active, 4)
        assert (len(idx), got) == (size, n) and len(idx) % 4 == 0


@pytest.mark.parametrize("out, message", [
    (lambda m: m[..., :-1], r"returned shape \(3, 24, 40, 23\), expected \(3, 24, 40, 24\)"),
    (lambda m: m.at[1, 2, 3, 4].set(jnp.nan), r"returned 1 value\(s\) .* first nan at index \(1, 2, 3, 4\)"),
    (lambda m: m + 0.6, r"returned \d+ value\(s\) that are not occupancy probabilities in \[0, 1\], first 1.1"),
])
def test_a_bad_prediction_is_a_clear_error(task, out, message):
    t, _ = task
    loop = make_loop("chs", predictor=ConstantPredictor(out=out))
    with pytest.raises(ValueError, match="predictor 'constant' " + message):
        loop.predict(loop.init_belief(t), t.unknown, jax.random.split(jax.random.key(0), 3))


def test_an_expansion_budget_makes_trials_independent_of_the_clock(task):
    """With loop.plan_max_expansions the wall clock no longer limits a plan: a timeout no
    plan could meet (1 µs) gives the same trial as a generous one, and a small budget ends
    the trial as plan_budget."""
    one = sub(task, slice(0, 1))
    runs = [make_loop("chs", max_iters=2, plan_timeout_s=t, plan_max_expansions=20_000).run(
        *one, np.array([7])) for t in (1e-6, 120.0)]
    for k in ("success", "num_iters", "num_contacts", "expansions", "failure", "path_length"):
        assert runs[0][k][0] == runs[1][k][0], k
    tight = make_loop("chs", max_iters=1, plan_max_expansions=50).run(*one, np.array([7]))
    assert tight["failure"][0] == "plan_budget" and 50 <= tight["expansions"][0] < 50 + 64


def test_contact_marks_and_first_link_sources(task):
    """`snapped` marks the robot's newly entered voxel nearest the estimate, `estimate` that one
    and the newly entered voxels within 3 cm of it, `point` the estimate's own voxel (erased
    here by free-wins); every contact that left a voxel counts in n_marked; first_link=base
    spans the whole arm, so its CHS set holds at least the voxels of the true first link's."""
    one = sub(task, slice(0, 1))
    runs = {}
    for mark, first in (("estimate", "true"), ("snapped", "true"), ("point", "true"),
                        ("estimate", "base")):
        m, belief = make_loop("chs", max_iters=1, contact_mark=mark, first_link=first,
                              contact_mark_radius_m=0.0 if mark == "point" else 0.03).run(
            *one, np.array([7]), return_belief=True)
        assert m["num_contacts"][0] == 1
        runs[mark, first] = (m, belief)
    marks = {k: np.asarray(b.contact[0]) for k, (_, b) in runs.items()}
    assert marks["snapped", "true"].sum() == 1
    assert marks["estimate", "true"].sum() > 1
    assert not (marks["snapped", "true"] & ~marks["estimate", "true"]).any()
    w = {k: np.asarray(partial_map(b.free[0], b.contact[0], task[0].unknown))
         for k, (_, b) in runs.items()}
    for k in (("estimate", "true"), ("snapped", "true")):
        assert (w[k][marks[k]] == 1.0).all() and runs[k][0]["num_marked"][0] == 1
    left = int((w["point", "true"] == 1.0).sum())
    assert runs["point", "true"][0]["num_marked"][0] == (left > 0)
    n_true = int(np.asarray(runs["estimate", "true"][1].data.kappa_valid[0]).sum())
    n_base = int(np.asarray(runs["estimate", "base"][1].data.kappa_valid[0]).sum())
    assert n_base >= n_true > 0
    with pytest.raises(ValueError,
                       match="contact_mark='voxel': must be one of estimate, snapped, point"):
        LoopConfig(contact_mark="voxel")


def test_paper_timing_is_a_constant_per_iteration(task):
    """backend timing `paper`: every executed iteration costs PAPER_ITERATION_S (29.3 s, the
    paper's Exec / Num Iter.), the snap to the lattice nothing; physical timing is the motion."""
    one = sub(task, slice(1, 2))  # scene 1: nothing in the way, one iteration
    paper = make_loop("chs", max_iters=1, backend=sim.GeometricConfig(timing="paper")).run(
        *one, np.array([8]))
    assert paper["num_iters"][0] == 1 and paper["success"][0]
    np.testing.assert_allclose(paper["exec_s"], 29.3, rtol=1e-6)
    physical = make_loop("chs", max_iters=1).run(*one, np.array([8]))
    assert 0 < physical["exec_s"][0] < 29.3
    for k in ("success", "num_iters", "expansions", "failure"):
        np.testing.assert_array_equal(paper[k], physical[k])


def test_a_localizer_that_needs_signals_is_refused_with_a_backend_that_records_none():
    cpf = CPFLocalizer(GRID, ROBOT)
    executor = sim.GeometricBackend(GRID, ROBOT)
    with pytest.raises(ValueError, match="contact=cpf needs a backend that records joint "
                                         "signals.*backend=geometric records none"):
        Loop(GRID, ROBOT, LoopConfig(), OFFSET, SHAPE, planner=PLANNERS.make("chs", GRID, ROBOT),
             executor=executor, localizer=cpf)


def _robot_voxels_brute(grid, spheres, margin):
    """numpy: the voxels of spheres (S, 4) by the voxelization rule written out per voxel
    (voxel v is a sphere's when |v - g|^2 <= ((r + |c - centre(g)| + margin) / h)^2, g the
    voxel holding the centre c), over the whole grid."""
    h = grid.voxel_size
    origin = np.asarray(grid.origin, np.float64)
    idx = np.stack(np.meshgrid(*[np.arange(n) for n in grid.shape], indexing="ij"), -1)
    out = np.zeros(grid.shape, bool)
    for c, r in zip(spheres[:, :3].astype(np.float64), spheres[:, 3].astype(np.float64)):
        g = np.floor((c - origin) / h)
        reach = (r + np.linalg.norm(c - (origin + (g + 0.5) * h)) + margin) / h
        out |= ((idx - g) ** 2).sum(-1) <= reach * reach + 1e-6
    return out


@pytest.mark.slow
def test_contact_marks_survive_the_free_space_around_them():
    """Straight start-goal motions of real scenes (blocked by construction) against the oracle's
    σ = 3 cm estimate, 24 draws per contact: `estimate` leaves a mark on the obstacle's side in
    at least 90 % of the contacts with an unknown obstacle (measured: every one), inside the
    voxels q_col newly entered (checked against a per-voxel numpy voxelization) and never in
    known-free space; `point` at radius 0 (the estimate's own voxel, the literal reading and the
    default before issue 23) is erased by free-wins in most."""
    from blindjax.world.scenes import get_domain, preset, sample_seeds

    draws, rates = 24, {}
    for domain in ("pipes", "shelf"):
        dom = get_domain(domain)
        grid = dom.grid()
        scenes = sample_seeds(domain, np.arange(4, dtype=np.uint32), preset(domain, "v1"))
        executor = sim.GeometricBackend(grid, ROBOT)
        world = executor.world_of(scenes)
        t = np.linspace(0, 1, 9)[None, :, None]
        q0, q1 = np.asarray(scenes.q_start)[:, None], np.asarray(scenes.q_goal)[:, None]
        path = jnp.asarray((1 - t) * q0 + t * q1, jnp.float32)
        b = path.shape[0]
        ex = executor(path, jnp.full((b,), 9, jnp.int32), world, jax.random.split(jax.random.key(0), b))
        unknown = np.asarray(scenes.unknown_mask())
        occupied = np.asarray(scenes.occupancy)
        localizer = OracleLocalizer(grid, ROBOT)
        counts = {"estimate": 0, "point": 0, "n": 0}
        for i in np.flatnonzero(np.asarray(ex.contact)):
            q_col = np.asarray(ex.q_col[i])
            free = np.asarray(ex.free[i]) & unknown
            entered = _robot_voxels_brute(grid, np.asarray(R.link_spheres(ROBOT, q_col)),
                                          W.swept_margin(grid)) & unknown & ~free
            if not (entered & occupied[i]).any():
                continue  # the contact is with known structure: nothing to mark
            one = jax.tree.map(lambda x, i=i: jnp.repeat(x[i:i + 1], draws, 0), ex)
            est = localizer(one, None, jax.random.split(jax.random.key(int(i)), draws))
            for rule, radius in (("estimate", 0.03), ("point", 0.0)):
                mark_one = functools.partial(contact_marks, grid, ROBOT, rule, radius,
                                             jnp.asarray(q_col),
                                             region=jnp.asarray(unknown & ~free))
                marks = np.asarray(jax.vmap(lambda p, f=mark_one: f(point=p))(est.point))
                survived = (marks & unknown & ~free).reshape(draws, -1).any(1)
                counts[rule] += int(survived.sum())
                if rule == "estimate":
                    assert not (marks & ~entered).any()  # only newly entered voxels
            counts["n"] += draws
        assert counts["n"] >= 2 * draws, (domain, counts)
        rates[domain] = {r: counts[r] / counts["n"] for r in ("estimate", "point")}
    for r in rates.values():
        assert r["estimate"] >= 0.9, rates
        assert r["point"] <= 0.3, rates


def test_an_ended_scene_plans_nothing_and_changes_no_other_plan(task):
    """The loop plans ended scenes with their goal at their start: their search stops at once,
    and the other scenes' plans are the plans made without it."""
    loop = make_loop("chs")
    belief = loop.with_levels(loop.init_belief(task[0]))
    plain = loop.plan(task[0], belief)
    ended = loop.plan(task[0], belief, ended=np.array([False, False, True]))
    assert int(plain.expansions[2]) > 1
    assert int(ended.expansions[2]) <= loop.config.search.pop_batch
    assert int(ended.status[2]) == search.FOUND and int(ended.path_len[2]) == 1
    for field in ("status", "expansions", "path_len", "path"):
        np.testing.assert_array_equal(np.asarray(getattr(ended, field))[:2],
                                      np.asarray(getattr(plain, field))[:2], err_msg=field)
