# @package _global_
# The paper's Table I: 200 random scenes per domain for every planner variant, 20 iterations
# at most, a deterministic plan budget (below; the paper: a 5 s timeout), Ŵ marking the voxel of the noisy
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
  # A deterministic plan budget instead of the paper's 5 s wall clock: the budget the `paper`
  # scene preset was calibrated under (results/tables/calibration_cpu/: 40,000 expansions, about
  # what the slowest plans of a 200-scene H100 call reached in 5 s, at pop_batch 64), so the
  # rows are the same on any GPU, or on a CPU, only slower, and each scene's trial does not
  # depend on what else runs beside it. `loop.plan_max_expansions=null` restores the paper's 5 s
  # wall clock (`loop.plan_timeout_s`), for which a GPU pays off with loop.pop_batch=256.
  plan_max_expansions: 40000
  pop_batch: 64
  # 40,000 expansions x 12 successors need 2^19 node slots (~27 MB per scene, ~5.5 GB for 200).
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
