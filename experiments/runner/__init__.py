"""The runner's library: configuration schemas (`config`), the trial store (`store`), scene
choices (`scene_choice`), a job and its loop (`job`), the Hydra app helpers (`app`, `callbacks`)
and how entry points compile (`compiling`, `fast_compile`). Every module of `experiments/`
itself is an entry point a user runs."""
