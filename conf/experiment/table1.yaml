# @package _global_
# The paper's Table I: 200 random scenes per domain for every planner variant, 20 iterations
# at most, 5 s planning timeout (the LoopConfig defaults), Ŵ marking the voxel of the noisy
# contact estimate (loop.contact_mark: estimate, the default), and the paper's execution
# timing (29.3 s per iteration), so Exec and Total compare. Every row runs at the same batch
# size with the same compaction (loop.compact_to).
#
#   python -m experiments.run experiment=table1
#
# runs the sweep below (no -m needed) into multirun/table1/<time>/<overrides>/. A killed sweep
# resumes where it stopped: rerun with hydra.sweep.dir=multirun/table1/<time>. Then
#   python -m experiments.tables multirun/table1/<time> --out results/tables/table1 --paper
n_scenes: 200      # paper: 200 random problem instances per domain
batch_size: 200    # one batched loop call per job on a GPU
loop:
  pop_batch: 256   # a GPU pays off with hundreds of nodes expanded per step and scene
  # A batched pop advances the frontier about one edge per step, and each step adds up to
  # pop_batch * 12 nodes: 2^16 slots fill after ~21 steps, short of a 60-100 edge path, so the
  # table needs 2^19 (~27 MB per scene, ~5.5 GB for 200 scenes).
  capacity: 524288
backend:
  timing: paper    # blindjax.sim.geometric.PAPER_ITERATION_S; `physical` is the motion's time

hydra:
  mode: MULTIRUN
  sweep:
    dir: multirun/table1/${now:%Y-%m-%d_%H-%M-%S}
  sweeper:
    params:
      domain: pipes,shelf
      planner: chs,cmax,wunknown
      # The predictor rows (GPU-trained checkpoints, results/predictors/README.md):
      # predictor=none,cnn,diffusion. The diffusion model wants a GPU (CPU: minutes a scene
      # per iteration at n_samples=50, and predictor.chunk=1 to fit 24 GB).
      predictor: none
