"""`predictor=truth`, the bound: exactly the scene's occupancy (touched objects or all), checked
against the world's own rasterizer; the loop and the runner hand it the truth only on purpose."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from blindjax import world as W
from blindjax.errors import ConfigError
from blindjax.occupancy.truth import TruthConfig, TruthPredictor
from blindjax.world import scenes as scene_lib
from blindjax.world.scenes.common import ROLE, STRUCTURE
from experiments.runner.job import refuse_unnamed_bound


@pytest.fixture(scope="module")
def pipes():
    return scene_lib.sample("pipes", jax.random.key(11), 2)


def raster(scenes, i, keep):
    """The world's rasterizer on scene i's primitives where `keep` (N,) holds, cropped."""
    prims = jax.tree.map(lambda x: x[i], scenes.primitives)
    prims = prims.replace(valid=prims.valid & jnp.asarray(keep))
    return np.asarray(scenes.crop_unknown(W.rasterize(scenes.grid, prims)))


def predict(pred, scenes, state):
    maps = jnp.full((scenes.n,) + tuple(scenes.unknown_shape), 0.5, jnp.float32)
    return np.asarray(pred(maps, jax.random.split(jax.random.key(0), scenes.n), state))


def test_all_is_the_rasterized_occupancy_of_every_object(pipes):
    pred = TruthPredictor("pipes", TruthConfig(mode="all"))
    assert pred.name == "truth-all" and pred.needs_truth and pred.informative
    got = predict(pred, pipes, pred.truth_of(pipes))
    for i in range(pipes.n):
        objects = ROLE[np.asarray(pipes.label[i])] != STRUCTURE
        want = raster(pipes, i, objects)
        assert want.any()
        np.testing.assert_array_equal(got[i], want.astype(np.float32))
        # the known structure (cabinet walls) is not predicted
        assert not (got[i].astype(bool) & raster(pipes, i, ~objects) & ~want).any()


def test_interacted_is_the_objects_touched_so_far(pipes):
    pred = TruthPredictor("pipes")
    state = pred.truth_of(pipes)
    assert pred.name == "truth-interacted" and not predict(pred, pipes, state).any()
    label = np.asarray(pipes.label)
    obstacle = np.flatnonzero((ROLE[label[0]] != STRUCTURE) & np.asarray(pipes.primitives.valid[0]))
    wall = np.flatnonzero(ROLE[label[1]] == STRUCTURE)[0]
    j = obstacle[0]
    centre = np.asarray(pipes.primitives.pose)[:, :, :3, 3]  # (B, N, 3): inside each primitive
    # scene 0 touches obstacle j; scene 1 touches a wall (known structure: not an object), and a
    # stop that was no contact touches nothing
    state = pred.observe(state, jnp.array([True, True]), jnp.asarray(centre[[0, 1], [j, wall]]))
    state = pred.observe(state, jnp.array([False, False]), jnp.asarray(centre[[0, 1], [obstacle[1], 0]]))
    got = predict(pred, pipes, state)
    keep = np.zeros(label.shape[1], bool)
    keep[j] = True
    np.testing.assert_array_equal(got[0], raster(pipes, 0, keep).astype(np.float32))
    assert not got[1].any()


def test_a_bound_must_be_named_to_run_in_table1():
    refuse_unnamed_bound("truth", "table1", ["experiment=table1", "predictor=truth"])
    refuse_unnamed_bound("truth", "table1", ["-m", "predictor=none,truth"])
    refuse_unnamed_bound("truth", None, [])  # outside the table's preset: a diagnosis run
    refuse_unnamed_bound("cnn", "table1", [])
    for argv in ([], ["predictor=glob(*)"], ["hydra.sweeper.params.predictor=truth"]):
        with pytest.raises(ConfigError, match="named on the command line"):
            refuse_unnamed_bound("truth", "table1", argv)
    with pytest.raises(ConfigError, match="one of interacted, all"):
        TruthConfig(mode="touched")


def test_the_loop_hands_the_truth_only_to_a_predictor_that_needs_it(pipes):
    from blindjax.loop import Loop, LoopConfig, task_of
    from blindjax.stages import BACKENDS, LOCALIZERS, PLANNERS

    robot = __import__("blindjax.robot", fromlist=["ur10e"]).ur10e()
    grid = pipes.grid
    stages = dict(planner=PLANNERS.make("wunknown", grid, robot),
                  executor=BACKENDS.make("geometric", grid, robot),
                  localizer=LOCALIZERS.make("oracle", grid, robot))
    args = (grid, robot, LoopConfig(), pipes.unknown_offset, pipes.unknown_shape)
    task, world = task_of(pipes), stages["executor"].world_of(pipes)
    truth = TruthPredictor("pipes")
    with pytest.raises(ValueError, match="reads the scenes' truth"):
        Loop(*args, predictor=truth, **stages).run(task, world, np.arange(2))
    with pytest.raises(ValueError, match="only for a predictor that needs it"):
        Loop(*args, **stages).run(task, world, np.arange(2), truth=truth.truth_of(pipes))


@pytest.mark.slow
def test_w_with_every_true_object_reaches_the_goal_without_a_contact(tmp_path):
    """Ŵ prunes what the bound says is occupied: knowing every object, one plan, no contact."""
    from hydra import compose, initialize_config_dir

    from experiments.runner import job as R
    from experiments.runner.config import CONFIG_DIR, to_spec

    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("config", overrides=[
            "~experiment", "domain=pipes", "planner=wunknown", "predictor=truth",
            "predictor.mode=all", "n_scenes=1", "batch_size=1", "loop.plan_max_expansions=40000",
            "loop.capacity=524288"])
    row = R.run_job(to_spec(cfg, output_dir=str(tmp_path)), progress=False).to_pylist()[0]
    assert row["predictor"] == "truth-all"
    assert row["success"] and row["num_iters"] == 1 and row["num_contacts"] == 0
