"""The runner's library: configuration schemas (`config`), the trial store (`store`), scene
choices (`scene_choice`), a job and its loop (`job`), the Hydra app helpers (`app`, `callbacks`)
and how entry points compile (`compiling`, `fast_compile`), the benchmarks' output (`bench_io`),
the trainer (`training`) and the contact study's ceilings (`contact_bounds`). Every module of
`experiments/` itself is an entry point a user runs; Table I's library is `experiments.report`,
the benchmarks are `experiments.benchmarks`."""
