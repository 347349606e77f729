"""Hydra entry point: run one job (n_scenes scenes of one domain with one planner variant).

    python -m experiments.run                       # the quickstart preset (a small sweep)
    python -m experiments.run -m domain=pipes,shelf planner=chs,cmax,wunknown
    python -m experiments.run experiment=table1     # the paper's Table I, predictor-free rows

Each job writes trials.parquet in its output directory, one batch at a time; rerunning a job
(same output directory) skips the trials it already holds.

A real scene (`scene=<name>` or `scene=PATH.yaml`, `backend=rtde`): the backend connects and
runs its pre-flight before anything is planned; the job directory's `hardware.json` records the
signal log's path, the pre-flight and any fault. A trial that ends on a hardware fault, SIGINT
or SIGTERM is stored with failure=hardware_<reason> and ends the job (a person must look at the
arm): one line says what happened and whether the stop was sent and acknowledged, and the exit
code is 3 for a fault, 128 + the signal for an interrupt, 1 for a refused pre-flight (no row).
"""

from __future__ import annotations

import experiments.runner.fast_compile  # noqa: F401  (before JAX starts: blindjax's imports start it)

# isort: split
import os
import pathlib
import sys

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig

from blindjax.errors import ConfigError
from blindjax.hardware import HardwareFault, PathRefused, PreflightRefused
from blindjax.hardware.scene import SceneError, parse_yaml
from experiments.runner.config import (
    CONFIG_DIR,
    ConfigFileError,
    check_config_yaml,
    domain_arguments,
    to_spec,
)
from experiments.runner.job import FAULT_EXIT, refuse_unnamed_bound, run_job

EXPECTED = (HardwareFault, PathRefused, PreflightRefused, SceneError, ConnectionError)
"""Errors a user of a real arm meets: said in one line, without a traceback."""


@hydra.main(config_path=str(CONFIG_DIR), config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    multirun = HydraConfig.get().mode == RunMode.MULTIRUN
    try:
        refuse_unnamed_bound(cfg.predictor.name, HydraConfig.get().runtime.choices.get(
            "experiment"), sys.argv[1:])
        run_job(to_spec(cfg))
    except KeyboardInterrupt as err:  # SIGINT or SIGTERM during a real trial, or Ctrl-C
        stop = getattr(err, "stop", "")
        print(f"{err or 'interrupted'}" + (f"; {stop}" if stop else "") +
              (f" (signal log: {err.log_dir})" if getattr(err, "log_dir", None) else ""),
              file=sys.stderr, flush=True)
        sys.exit(128 + getattr(err, "signum", 2))
    except EXPECTED + (ConfigError,) as err:
        if isinstance(err, ConfigError) and os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        print(f"error: {err}", file=sys.stderr, flush=True)
        sys.exit(FAULT_EXIT if isinstance(err, (HardwareFault, PathRefused)) else 1)
    except Exception as err:
        # Hydra prints the traceback once, in a multirun only after every other job has run:
        # name the broken job now, so a long sweep does not hide it for hours.
        if multirun:
            print(f"job {HydraConfig.get().job.num} failed: {type(err).__name__}: {err}",
                  file=sys.stderr, flush=True)
        raise


def scene_arguments(argv: list[str]) -> list[str]:
    """The command line with `scene=PATH.yaml` (a scene file named by path, as the scene
    files' headers show) turned into `scene_file=ABSOLUTE_PATH`, and a malformed scene file
    named by path refused now, naming its file and line (SceneError) instead of in Hydra's
    composition (one named by name is in conf/scene, which check_config_yaml parses)."""
    out = []
    for arg in argv:
        key, _, value = arg.partition("=")
        if key.lstrip("+~") != "scene" or not value or value == "null":
            out.append(arg)
            continue
        names = value.split(",")
        paths = [pathlib.Path(v) for v in names]
        if all(p.suffix in (".yaml", ".yml") or len(p.parts) > 1 for p in paths):
            for p in paths:
                if not p.is_file():
                    raise SceneError(f"scene file {p} does not exist")
                parse_yaml(p)
            out.append("scene_file=" + ",".join(str(p.resolve()) for p in paths))
            continue
        out.append(arg)
    return out


if __name__ == "__main__":
    try:
        sys.argv[1:] = scene_arguments(sys.argv[1:])
        check_config_yaml(sys.argv[1:])
        sys.argv[1:] = domain_arguments(sys.argv[1:])
    except (SceneError, ConfigFileError, ConfigError) as err:
        sys.exit(f"error: {err}")
    main()
