# @package _global_
# Quickstart: a few scenes per domain with the CHS and CMAX planners (no predictor).
#
#   python -m experiments.run experiment=quickstart
#
# runs 4 jobs, one after another, without -m (hydra.mode: MULTIRUN): {pipes, shelf} x {chs, cmax},
# 2 scenes each, into multirun/quickstart/<time>/domain=...,planner=.../trials.parquet. Then
#   python -m experiments.tables multirun/quickstart/<time>
# Overrides still apply, e.g. `experiment=quickstart n_scenes=8`.
n_scenes: 2        # per job: 2 scenes x {chs, cmax} per domain keeps the CPU run near 5 minutes
batch_size: 2
loop:
  # A deterministic plan budget instead of the paper's 5 s wall clock: 2 CPU cores expand
  # ~5,000 nodes in 5 s, too few for the first plan of most `paper` pipes scenes, while 40,000
  # is about what an H100 plan reaches in 5 s (results/tables/calibration_cpu/README.md), so the
  # quickstart's trials are the GPU's, only slower. `loop.plan_max_expansions=null` restores the
  # wall clock.
  plan_max_expansions: 40000
  capacity: 524288   # 40,000 expansions x 12 successors need the table of experiment=table1

hydra:
  mode: MULTIRUN
  sweep:
    dir: multirun/quickstart/${now:%Y-%m-%d_%H-%M-%S}
  sweeper:
    params:
      domain: pipes,shelf
      planner: chs,cmax
