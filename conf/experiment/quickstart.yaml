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

hydra:
  mode: MULTIRUN
  sweep:
    dir: multirun/quickstart/${now:%Y-%m-%d_%H-%M-%S}
  sweeper:
    params:
      domain: pipes,shelf
      planner: chs,cmax
