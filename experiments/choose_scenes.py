"""Choose the scenes of a job's configuration and write them where the runner looks them up.

    python -m experiments.choose_scenes --out results/scenes experiment=table1 domain=pipes

Without --out the choices go to the cache (`experiments.runner.scene_choice.cache_dir`). The shipped
`results/scenes/` files are made this way, for `experiment=table1` in each domain.
"""

import experiments.runner.fast_compile  # noqa: F401  (before JAX starts: blindjax's imports start it)

# isort: split
import argparse
import pathlib
import tempfile

from hydra import compose, initialize_config_dir

from experiments.runner.config import CONFIG_DIR, to_spec
from experiments.runner.job import Job
from experiments.runner.scene_choice import cache_dir


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--out", type=pathlib.Path, default=None,
                    help=f"directory to write the choices to (default: the cache, {cache_dir()})")
    ap.add_argument("overrides", nargs="*", help="Hydra overrides of the job, e.g. domain=shelf")
    a = ap.parse_args(argv)
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("config", overrides=a.overrides)
    spec = to_spec(cfg, output_dir=tempfile.mkdtemp(prefix="scene_choice-"))
    job = Job(spec)
    indices = list(range(spec.n_scenes))
    chosen = {}
    for k in range(0, len(indices), spec.batch_size):
        batch = indices[k:k + spec.batch_size]
        seeds, _ = job.scenes_for(batch)
        chosen.update(zip(batch, seeds))
    job.choices.record(chosen, a.out)
    print(f"{len(chosen)} {spec.domain} scenes -> {(a.out or job.choices.write_dir) / job.choices.name}")


if __name__ == "__main__":
    main()
