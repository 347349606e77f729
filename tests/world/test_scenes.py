"""Scene domains checked against independent oracles: numpy signed distances, MuJoCo contacts
and the flange site, MJX's model conversion; their settings against fingerprints of the scenes
from before the settings existed."""

import hashlib
import pathlib

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

import blindjax.robot as R
from blindjax.errors import ConfigError
from blindjax.world import (
    BOX,
    CAPSULE,
    CYLINDER,
    distance_field,
    edge_collision,
    n_samples,
    rasterize,
)
from blindjax.world.scenes import (
    CABINET,
    LABELS,
    ROLE,
    Domain,
    PipesConfig,
    ShelfConfig,
    common,
    domain_names,
    generate,
    get_domain,
    preset,
    register_domain,
    sample,
    sample_one,
    sample_seeds,
)

ROBOT = R.ur10e()
N = 3


@pytest.fixture(scope="module")
def pipes():
    return sample("pipes", jax.random.key(0), N)


@pytest.fixture(scope="module")
def shelf():
    return sample("shelf", jax.random.key(0), N)


@pytest.fixture(scope="module", params=["pipes", "shelf"])
def scenes(request, pipes, shelf):
    return {"pipes": pipes, "shelf": shelf}[request.param]


def _count(scenes, i, *names):
    lab = np.asarray(scenes.label[i])[np.asarray(scenes.primitives.valid[i])]
    return int(np.isin(lab, [LABELS.index(n) for n in names]).sum())


# ---------------------------------------------------------------------------------------------
# API and validation


def test_registry_lists_domains_and_rejects_bad_inputs():
    assert {"pipes", "shelf", "empty"} <= set(domain_names())
    with pytest.raises(ValueError, match="valid domains: .*pipes.*shelf"):
        sample("kitchen", jax.random.key(0), 2)
    with pytest.raises(ValueError, match="valid domains"):
        sample_one("kitchen", 0)
    for bad_n in (0, -3, 2.5, "4", True):
        with pytest.raises(ValueError, match="n must be"):
            sample("pipes", jax.random.key(0), bad_n)
    with pytest.raises(ValueError, match="PRNG key"):
        sample("pipes", "not a key", 2)
    for bad_seed in (-1, 2**32, 1.5):
        with pytest.raises(ValueError, match="seed must be"):
            sample_one("pipes", bad_seed)
    with pytest.raises(ValueError, match="already registered"):
        register_domain(get_domain("pipes"))
    with pytest.raises(TypeError):
        register_domain("pipes")
    bad = Domain(**{**get_domain("empty").__dict__, "name": "bad_shape",
                    "cabinet": common.Cabinet(unknown_shape=(24, 40, 30))})
    with pytest.raises(ValueError, match="multiples of 8"):
        register_domain(bad)


def test_determinism_and_regeneration(pipes):
    again = sample("pipes", jax.random.key(0), N)
    for a, b in zip(jax.tree.leaves(pipes), jax.tree.leaves(again)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    other = sample("pipes", jax.random.key(1), N)  # same batch bucket: no new compilation
    assert not np.array_equal(np.asarray(other.seeds), np.asarray(pipes.seeds))
    assert not np.allclose(np.asarray(other.q_goal), np.asarray(pipes.q_goal))
    one = sample_one("pipes", int(pipes.seeds[1]))
    ref = pipes.take(1)
    assert one.n == 1 and ref.n == 1
    for a, b in zip(jax.tree.leaves(one), jax.tree.leaves(ref)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_accelerator_scheduling_gives_the_same_scenes(pipes, monkeypatch):
    """With oversample() = 4 (an accelerator's setting) each round dispatches several calls and
    gives every pending seed several attempts; the first valid attempt per seed is still kept."""
    from blindjax.world.scenes import generate

    monkeypatch.setattr(generate, "oversample", lambda: 4)
    stats: dict = {}
    again = generate.sample_seeds("pipes", np.asarray(pipes.seeds), batch_size=4, stats=stats)
    assert stats["attempts"] >= 3 * 4  # several calls in the first round
    for a, b in zip(jax.tree.leaves(pipes), jax.tree.leaves(again)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_batched_pytree_fields(scenes):
    n, grid = scenes.n, scenes.grid
    x, y, z = grid.shape
    assert (x, y, z) == CABINET.grid_shape and grid.voxel_size == CABINET.voxel_size
    assert scenes.occupancy.shape == (n, x, y, z) and scenes.occupancy.dtype == jnp.bool_
    assert scenes.known_occupancy.shape == (n, x, y, z)
    assert scenes.q_start.shape == scenes.q_goal.shape == (n, 6)
    assert scenes.primitives.kind.shape == (n, get_domain(scenes.domain).n_primitives())
    assert scenes.seeds.dtype == jnp.uint32 and scenes.seeds.shape == (n,)
    # vmap over scenes with the grid unmapped
    occupied = jax.vmap(lambda s: jnp.sum(s.occupancy), in_axes=(scenes.vmap_axes(),))(scenes)
    np.testing.assert_array_equal(occupied, np.asarray(scenes.occupancy).sum((1, 2, 3)))


# ---------------------------------------------------------------------------------------------
# Content


def test_pipe_counts_and_radii(pipes):
    assert pipes.config == PipesConfig()
    for i in range(pipes.n):
        assert 5 <= _count(pipes, i, "pipe") <= 12
        valid = np.asarray(pipes.primitives.valid[i])
        pipe = valid & (np.asarray(pipes.label[i]) == LABELS.index("pipe"))
        assert (np.asarray(pipes.primitives.kind[i])[pipe] == CAPSULE).all()
        r = np.asarray(pipes.primitives.size[i, :, 0])[pipe]
        assert (r >= 0.01 - 1e-6).all() and (r <= 0.03 + 1e-6).all()
        assert _count(pipes, i, "valve") == 2
        # most pipes span the cabinet from one side wall to the other
        pose = np.asarray(pipes.primitives.pose[i])[pipe]
        half = np.asarray(pipes.primitives.size[i, :, 1])[pipe]
        span_y = np.abs(pose[:, 1, 2]) * 2 * half
        assert (span_y > 0.8).mean() >= 0.5


def test_shelf_counts(shelf):
    for i in range(shelf.n):
        assert 1 <= _count(shelf, i, "partition") <= 4
        assert 6 <= _count(shelf, i, "book", "box", "bottle", "can") <= 12
        assert _count(shelf, i, "target") == 1


def test_unknown_region_is_the_cabinet_interior(scenes):
    off, shape = np.asarray(scenes.unknown_offset), np.asarray(scenes.unknown_shape)
    assert (shape % 8 == 0).all() and (off >= 0).all()
    assert (off + shape <= np.asarray(scenes.grid.shape)).all()
    mask = scenes.unknown_mask()
    occ, known = np.asarray(scenes.occupancy), np.asarray(scenes.known_occupancy)
    np.testing.assert_array_equal(known, occ & ~mask)
    assert scenes.crop_unknown(occ).shape == (scenes.n, *shape)
    # the region's voxel centres lie between the walls' inner faces; the wall layers around it
    # are occupied in every scene (back wall, sides, bottom, top)
    lo, hi = CABINET.faces
    centres = np.asarray(scenes.grid.centers())[scenes.unknown_slices].reshape(-1, 3)
    assert (centres > lo).all() and (centres < hi).all()
    ox, oy, oz = off
    sx, sy, sz = shape
    core = (slice(ox + 2, ox + sx - 2), slice(oy + 2, oy + sy - 2), slice(oz + 2, oz + sz - 2))
    for i in range(scenes.n):
        assert known[i, ox + sx][core[1], core[2]].all()          # back wall
        assert known[i, core[0], oy - 1][:, core[2]].all()        # side walls
        assert known[i, core[0], oy + sy][:, core[2]].all()
        assert known[i, core[0], core[1], oz - 1].all()           # bottom
        assert known[i, core[0], core[1], oz + sz].all()          # top / counter
        inside = occ[i][scenes.unknown_slices]
        assert 0.005 < inside.mean() < 0.6


def _sdf_numpy(kind, pose, size, p):
    """float64 signed distances of points p (M, 3) to one primitive."""
    local = (p - pose[:3, 3]) @ pose[:3, :3]
    if kind == BOX:
        q = np.abs(local) - size
        return np.linalg.norm(np.maximum(q, 0), axis=-1) + np.minimum(q.max(-1), 0)
    if kind == CYLINDER:
        q = np.stack([np.linalg.norm(local[:, :2], axis=-1) - size[0],
                      np.abs(local[:, 2]) - size[1]], -1)
        return np.linalg.norm(np.maximum(q, 0), axis=-1) + np.minimum(q.max(-1), 0)
    z = np.clip(local[:, 2], -size[1], size[1])
    return np.linalg.norm(local - np.stack([0 * z, 0 * z, z], -1), axis=-1) - size[0]


def test_occupancy_is_the_rasterized_primitives(scenes):
    grid = scenes.grid
    i = scenes.n - 1
    prims = jax.tree.map(lambda x: x[i], scenes.primitives)
    np.testing.assert_array_equal(np.asarray(rasterize(grid, prims)),
                                  np.asarray(scenes.occupancy[i]))
    # brute force at random voxels plus every voxel near each obstacle
    rng = np.random.default_rng(0)
    idx = [rng.integers(0, grid.shape, (4000, 3))]
    kind = np.asarray(prims.kind)
    pose = np.asarray(prims.pose, np.float64)
    size = np.asarray(prims.size, np.float64)
    valid = np.asarray(prims.valid)
    for j in np.flatnonzero(valid & (ROLE[np.asarray(scenes.label[i])] != common.STRUCTURE)):
        c = np.floor((pose[j, :3, 3] - np.asarray(grid.origin)) / grid.voxel_size).astype(int)
        idx.append(np.clip(c + rng.integers(-4, 5, (200, 3)), 0, np.asarray(grid.shape) - 1))
    idx = np.concatenate(idx)
    p = np.asarray(grid.origin, np.float64) + (idx + 0.5) * grid.voxel_size
    d = np.min([_sdf_numpy(kind[j], pose[j], size[j], p) for j in np.flatnonzero(valid)], axis=0)
    want = d <= 0.5 * grid.voxel_size
    got = np.asarray(scenes.occupancy[i])[tuple(idx.T)]
    clear = np.abs(d - 0.5 * grid.voxel_size) > 1e-5      # float32 ties at the threshold
    np.testing.assert_array_equal(got[clear], want[clear])
    assert want.any() and (~want).any()


# ---------------------------------------------------------------------------------------------
# Start, goal and the witness path against MuJoCo


def _contacts(model, data, q):
    data.qpos[:] = np.asarray(q, np.float64)
    mujoco.mj_forward(model, data)
    return [data.contact[k].dist for k in range(data.ncon)]


def test_start_goal_and_witness_are_collision_free_in_mujoco(scenes):
    lo, hi = np.asarray(ROBOT.q_min), np.asarray(ROBOT.q_max)
    for i in range(scenes.n):
        model = mujoco.MjModel.from_xml_string(scenes.mjcf(i))
        data = mujoco.MjData(model)
        for q in (scenes.q_start[i], scenes.q_goal[i]):
            assert np.all(np.asarray(q) >= lo) and np.all(np.asarray(q) <= hi)
            R.check_q(ROBOT, np.asarray(q))
            assert all(dist > 0 for dist in _contacts(model, data, q))
        np.testing.assert_allclose(scenes.witness[i, 0], scenes.q_start[i])
        np.testing.assert_allclose(scenes.witness[i, -1], scenes.q_goal[i])
        for q in np.asarray(scenes.witness[i]):
            assert all(dist > 0 for dist in _contacts(model, data, q))


def test_goal_flange_at_target_and_start_outside(scenes):
    front = CABINET.wall_centres[0][0] - CABINET.wall_half
    for i in range(scenes.n):
        model = mujoco.MjModel.from_xml_string(scenes.mjcf(i))
        data = mujoco.MjData(model)
        _contacts(model, data, scenes.q_goal[i])
        site = data.site("dh6")
        np.testing.assert_allclose(site.xpos, scenes.target_pos[i], atol=1.5e-3)
        assert site.xmat.reshape(3, 3)[:, 2] @ np.array([1.0, 0, 0]) > 0.999
        assert site.xpos[0] > front + 0.2                      # deep inside the cabinet
        # the goal is `goal_standoff` straight in front of the valve / target
        valid = np.asarray(scenes.primitives.valid[i])
        goal = np.flatnonzero(valid & (ROLE[np.asarray(scenes.label[i])] == common.GOAL))
        ahead = np.asarray(scenes.target_pos[i], np.float64) + np.outer(
            [0.0, CABINET.goal_standoff - 0.002, CABINET.goal_standoff + 0.005], [1.0, 0, 0])
        d = np.min([_sdf_numpy(int(scenes.primitives.kind[i, j]),
                               np.asarray(scenes.primitives.pose[i, j], np.float64),
                               np.asarray(scenes.primitives.size[i, j], np.float64), ahead)
                    for j in goal], axis=0)
        np.testing.assert_allclose(d[0], CABINET.goal_standoff, atol=2e-3)
        assert d[1] > 0 and d[2] < 0
        _contacts(model, data, scenes.q_start[i])
        assert data.site("dh6").xpos[0] < front - 0.1
        spheres = np.asarray(R.link_spheres(ROBOT, scenes.q_start[i]))
        assert (spheres[:, 0] + spheres[:, 3] < front).all()   # the whole arm is outside


def test_witness_solves_and_straight_path_is_blocked(scenes):
    grid = scenes.grid
    w = np.asarray(scenes.witness)
    t_witness = n_samples(ROBOT, grid, w[:, :-1], w[:, 1:])
    q0, q1 = np.asarray(scenes.q_start), np.asarray(scenes.q_goal)
    t_straight = n_samples(ROBOT, grid, q0, q1)

    @jax.jit
    def check(occ, w):
        df = distance_field(grid, occ)
        witness_hit, _ = edge_collision(grid, df, ROBOT, w[:-1], w[1:], n_samples=t_witness)
        straight_hit, _ = edge_collision(grid, df, ROBOT, w[0], w[-1], n_samples=t_straight)
        return witness_hit.any(), straight_hit

    for i in range(scenes.n):
        witness_hit, straight_hit = check(scenes.occupancy[i], scenes.witness[i])
        assert not bool(witness_hit)
        assert bool(straight_hit)


def test_mjcf_compiles_for_mjx(scenes):
    model = mujoco.MjModel.from_xml_string(scenes.mjcf(0))
    assert model.nq == 6
    kinds = set(np.asarray(model.geom_type).tolist())
    assert int(mujoco.mjtGeom.mjGEOM_BOX) in kinds
    mjx.put_model(model)  # raises NotImplementedError for a cylinder-box (or other) pair
    with pytest.raises(IndexError):
        scenes.mjcf(scenes.n)


# ---------------------------------------------------------------------------------------------
# Settings: validation, presets, reproducibility

# `sample_seeds(domain, [0, 1, 2])` as the code before the settings existed made them (commit
# 29a414e, run from a worktree with PYTHONPATH pointing at it, on an AMD EPYC CPU, jax 0.10.2):
# occupancy (packed bits), q_start, q_goal, witness, the primitives' kind, pose, size, valid
# and label. Compared with tolerances, not a hash: XLA's CPU code rounds differently on other
# CPUs (sha256 fingerprints of the same code's scenes differed between an Intel Xeon and this
# AMD EPYC in one scene of each domain), while a change of the generator moves whole obstacles.
# The sha256 fingerprints (`_fingerprint`) of the same scenes made on the development CPU
# (Intel Xeon) by that commit: a CPU that reproduces them bit for bit needs no tolerance.
V1_FINGERPRINTS = {
    "pipes": ("1bc41a993496cf18", "5c6353363b1022c3", "c28ac669931a9390"),
    "shelf": ("8824a1088f6e5b0c", "16940f668f507e6e", "4eac137b2ecae4cf"),
    "empty": ("adfd5974d9bed153", "1b9a443ac6a5bb0a", "13ca0d91b3b7fb5d"),
}
V1_SCENES = pathlib.Path(__file__).with_name("data") / "v1_scenes.npz"
V1_EXACT = ("kind", "valid", "label")
V1_FLOAT = ("q_start", "q_goal", "witness", "pose", "size")


def test_default_settings_are_the_paper_preset():
    """The calibrated `paper` preset is the default of pipes and shelf (the fingerprint test
    below keeps "v1" pinned); the empty domain has only v1."""
    for name, default in (("pipes", "paper"), ("shelf", "paper"), ("empty", "v1")):
        dom = get_domain(name)
        assert dom.config_class() == preset(name, default)
        assert hash(dom.config_class()) == hash(preset(name, default))
    assert preset("pipes", "paper") != preset("pipes", "v1")
    assert preset("shelf", "paper") != preset("shelf", "v1")
    assert get_domain("pipes").n_primitives(PipesConfig(max_pipes=7)) == \
        get_domain("pipes").n_primitives() - 5


def _fingerprint(scenes, i):
    h = hashlib.sha256()
    h.update(np.packbits(np.asarray(scenes.occupancy[i])).tobytes())
    for a in (scenes.q_start[i], scenes.q_goal[i], scenes.witness[i]):
        h.update(np.asarray(a, np.float32).tobytes())
    p = scenes.primitives
    for a in (p.kind[i], p.pose[i], p.size[i], p.valid[i], scenes.label[i]):
        h.update(np.asarray(a).tobytes())
    return h.hexdigest()[:16]


@pytest.mark.skipif(jax.default_backend() != "cpu", reason="the v1 scenes were made on a CPU")
@pytest.mark.parametrize("name", ["pipes", "shelf", "empty"])
def test_v1_scenes_are_those_from_before_the_settings(name):
    scenes = sample_seeds(name, np.array([0, 1, 2], np.uint32), preset(name, "v1"))
    if tuple(_fingerprint(scenes, i) for i in range(3)) == V1_FINGERPRINTS[name]:
        return  # bit-identical, as on the development CPU
    want = np.load(V1_SCENES)
    p = scenes.primitives
    got = {"q_start": scenes.q_start, "q_goal": scenes.q_goal, "witness": scenes.witness,
           "kind": p.kind, "pose": p.pose, "size": p.size, "valid": p.valid, "label": scenes.label}
    for k in V1_EXACT:
        np.testing.assert_array_equal(np.asarray(got[k]), want[f"{name}/{k}"], err_msg=k)
    for k in V1_FLOAT:
        np.testing.assert_allclose(np.asarray(got[k]), want[f"{name}/{k}"], atol=1e-4, err_msg=k)
    occupancy = np.unpackbits(want[f"{name}/occupancy"], axis=-1).astype(bool)
    differ = int(np.sum(np.asarray(scenes.occupancy) != occupancy))
    assert differ <= 8, f"{differ} voxels differ from the v1 scenes' occupancy"


@pytest.mark.parametrize("cls, changes, field", [
    (PipesConfig, {"clearance": -0.01}, "clearance"),
    (PipesConfig, {"clearance": float("nan")}, "clearance"),
    (PipesConfig, {"clearance": True}, "clearance"),
    (PipesConfig, {"direct_probability": 1.5}, "direct_probability"),
    (PipesConfig, {"direct_probability": -0.1}, "direct_probability"),
    (PipesConfig, {"clearance_from_link": 7}, "clearance_from_link"),
    (PipesConfig, {"min_pipes": 8, "max_pipes": 6}, "max_pipes"),
    (PipesConfig, {"max_pipes": 2.5}, "max_pipes"),
    (PipesConfig, {"radius_min": 0.04}, "radius_max"),
    (PipesConfig, {"max_blockers": -1}, "max_blockers"),
    (PipesConfig, {"blocker_points": 0}, "blocker_points"),
    (PipesConfig, {"span_fraction": 2.0}, "span_fraction"),
    (ShelfConfig, {"min_objects": 13}, "max_objects"),
    (ShelfConfig, {"max_partitions": 0, "min_partitions": 0}, "max_partitions"),
    (ShelfConfig, {"object_gap": -0.001}, "object_gap"),
    (ShelfConfig, {"entry_offset": -0.1}, "entry_offset"),
])
def test_settings_reject_bad_values_naming_field_and_value(cls, changes, field):
    with pytest.raises(ConfigError) as info:
        cls(**changes)
    assert isinstance(info.value, ValueError) and info.value.field == field
    assert str(info.value).startswith(f"{field}={info.value.value!r}: must be")


def test_settings_are_plain_hashable_values_of_their_domain():
    cfg = PipesConfig(clearance=0, max_pipes=np.int64(9))
    assert cfg.clearance == 0.0 and type(cfg.clearance) is float and type(cfg.max_pipes) is int
    assert cfg == PipesConfig(clearance=0.0, max_pipes=9) and hash(cfg) == hash(
        PipesConfig(clearance=0.0, max_pipes=9))
    with pytest.raises(TypeError, match="PipesConfig, got ShelfConfig"):
        sample_one("pipes", 0, ShelfConfig())
    with pytest.raises(ValueError, match="no preset 'v2'; presets: paper, v1"):
        preset("pipes", "v2")


def _witness_gap(scenes, i, first_link):
    """float64 smallest gap between the obstacles and the witness spheres the generator keeps
    clear (links >= first_link at the witness configurations and their midpoints)."""
    spheres = np.asarray(generate.witness_spheres(ROBOT, jnp.asarray(scenes.witness[i]),
                                                  first_link), np.float64)
    p = scenes.primitives
    obstacle = np.asarray(p.valid[i]) & (ROLE[np.asarray(scenes.label[i])] == common.OBSTACLE)
    return min(np.min(_sdf_numpy(int(p.kind[i, j]), np.asarray(p.pose[i, j], np.float64),
                                 np.asarray(p.size[i, j], np.float64), spheres[:, :3])
                      - spheres[:, 3]) for j in np.flatnonzero(obstacle))


def test_obstacles_keep_the_clearance_from_the_witness(scenes):
    cfg = scenes.config
    for i in range(scenes.n):
        assert _witness_gap(scenes, i, cfg.clearance_from_link) > cfg.clearance - 1e-4


def test_settings_reach_the_generator_and_regenerate(pipes):
    cfg = PipesConfig(clearance=0.05, min_pipes=6, max_pipes=6, max_blockers=1)
    seeds = np.asarray(pipes.seeds[:2])
    scenes = sample_seeds("pipes", seeds, cfg)
    assert scenes.config == cfg
    assert scenes.primitives.kind.shape[1] == get_domain("pipes").n_primitives(cfg)
    for i in range(scenes.n):
        assert _count(scenes, i, "pipe") == 6
        assert _witness_gap(scenes, i, 3) > 0.05 - 1e-4
    assert not np.array_equal(np.asarray(scenes.occupancy), np.asarray(pipes.occupancy[:2]))
    one = sample_one("pipes", int(seeds[1]), cfg)
    for a, b in zip(jax.tree.leaves(one), jax.tree.leaves(scenes.take(1))):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


@pytest.mark.slow  # 50 s: 33+ attempts of the hardest setting's generator
def test_a_constrained_setting_gets_the_attempts_it_needs():
    # The calibration's hardest pipes setting accepts ~8 % of attempts; this seed's first valid
    # scene comes after its 32nd attempt, where sample_seeds used to give up (a 100-scene job of
    # that setting then failed outright).
    cfg = PipesConfig(clearance=0.0, direct_probability=0.0, max_blockers=8, blocker_points=12)
    stats = {}
    scenes = sample_seeds("pipes", [171908626], cfg, stats=stats)
    assert scenes.n == 1 and stats["attempts"] > 32
    with pytest.raises(RuntimeError, match="seed 171908626 produced no valid scene in 32 "
                                           "attempts .* pass a larger max_attempts"):
        sample_seeds("pipes", [171908626], cfg, max_attempts=32)
