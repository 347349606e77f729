# blindjax experiment config (Hydra). One job = n_scenes scenes of one domain, one planner
# variant (planner x predictor), one execution backend and one contact localizer. Every setting's
# default, reason and check live in a library dataclass (experiments/runner/config.py lists which);
# `python -m experiments.run --cfg job` prints the composed configuration.
#
#   python -m experiments.run                           # the quickstart preset (4 small jobs)
#   python -m experiments.run domain=shelf planner=cmax # pick other group options
#   python -m experiments.run ~experiment domain=shelf  # one single job, no preset
#   python -m experiments.run experiment=table1         # preset: the paper's Table I sweep
#   python -m experiments.run -m planner=chs,cmax,wunknown domain=pipes,shelf
defaults:
  - base_config          # root schema: unknown keys / wrong types fail at composition
  - domain: pipes
  - planner: chs
  - predictor: none
  - backend: geometric
  - contact: oracle
  - scene: null         # scene=<name>: a real scene, conf/scene/<name>.yaml (backend=rtde|replay)
  - _self_
  # Presets come after _self_ so that they can override the top-level values below. The
  # default preset is the quickstart; `experiment=table1` picks the paper's sweep instead.
  - experiment: quickstart

seed: 0            # base seed; scene i of a job comes from (seed, i): reruns repeat scenes
n_scenes: 4        # scenes per job; small so a bare run finishes quickly (table1 uses 200)
batch_size: 4      # scenes per batched plan-execute loop call (vmapped); raise on a GPU
devices: null      # split each batch's scenes across this many local devices (null = all)
# loop: the loop's and the search's settings (blindjax.loop.LoopConfig): max_iters (paper: 20),
# plan_timeout_s (paper: 5 s), eps, pop_batch, capacity, resolution, ...; e.g. loop.eps=3.
# Where the trial table (trials.parquet) goes: the job's own Hydra output directory. Point it at
# an earlier job's directory to resume that job (finished scenes are skipped).
output_dir: ${hydra:runtime.output_dir}

hydra:
  job_logging:
    loggers:   # libraries' INFO chatter (orbax's checkpoint steps, jax's absent-TPU probe) stays out
      absl: {level: WARNING}
      jax._src.xla_bridge: {level: WARNING}
      matplotlib: {level: WARNING}
  callbacks:
    failure:
      _target_: experiments.runner.callbacks.ReportFailure  # names a failed job as it ends
    table:
      _target_: experiments.runner.callbacks.PrintTable   # prints Table I when a sweep ends
  job:
    chdir: false       # keep the launch directory as cwd; outputs go to output_dir explicitly
    config:
      override_dirname:
        exclude_keys: [experiment, output_dir, devices]   # the preset is already in the sweep dir name
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    # e.g. multirun/2026-12-13_17-05-00/domain=pipes,planner=chs (presets put their name first).
    # The subdir depends only on the job's overrides, not on its position in the sweep, so a
    # sweep rerun with the same hydra.sweep.dir finds each job's earlier trials and resumes them.
    dir: multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.override_dirname}
