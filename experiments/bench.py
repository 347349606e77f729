"""Benchmarks (not tests), one entry point: each subcommand writes
results/bench/<what>_<device>.json, naming the device, the jax version and its settings.

    python -m experiments.bench world      [--batches 1,1000,100000]   edge tests, scene generation
    python -m experiments.bench plan       [--scenes 20 --batch 200 --kappas 0,5,15]   CHS plan calls
    python -m experiments.bench step       [--batch 200 --kappas 0,5,15]   one search step's edge costs
    python -m experiments.bench heuristic  [--domain pipes --scenes 10]   a workspace BFS heuristic
    python -m experiments.bench cpf        [--batches 1,16,64]   the particle filter and the posterior
    python -m experiments.bench mjx step|loop [--batches 1,64,200,1024]   the MJX backend
    python -m experiments.bench predictors [--batches 1,200 --fresh]   CNN and diffusion, training
    python -m experiments.bench cold-start [--scenes 2 | --from-job DIR...]   first plan, compiles
    python -m experiments.bench shard      [--scenes 8]   a device mesh gives the unsharded trials
    python -m experiments.bench breakdown  [--scenes 8 | --from-trials DIR...]   stage times, lane use

`python -m experiments.bench NAME --help` lists a subcommand's options. Timings exclude
compilation (one warm-up call per shape) and take the median of repeats, synchronising on the
outputs. Every subcommand but `predictors` compiles with XLA's fast-compile default
(`experiments.runner.compiling`); `predictors` keeps XLA's autotuner, which its kernels
(convolutions) may pay for, and records the level it ran at.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from dataclasses import dataclass

from experiments.runner.compiling import fast_gpu_compile  # JAX imported, its backend not started


@dataclass(frozen=True)
class Command:
    module: str
    summary: str
    add: str = "add_arguments"
    run: str = "run"
    fast_compile: bool = True


COMMANDS = {
    "world": Command("experiments.benchmarks.world", "edge tests and scene generation per second"),
    "plan": Command("experiments.benchmarks.planning", "CHS plan calls with given hypothesis sets",
                    "add_plan_arguments", "run_plan"),
    "step": Command("experiments.benchmarks.planning", "one search step's edge costs",
                    "add_step_arguments", "run_step"),
    "heuristic": Command("experiments.benchmarks.heuristic",
                         "would a workspace BFS heuristic cut expansions?"),
    "cpf": Command("experiments.benchmarks.cpf", "the contact particle filter and the posterior"),
    "mjx": Command("experiments.benchmarks.mjx", "the MJX backend: raw steps, control steps, loop"),
    "predictors": Command("experiments.benchmarks.predictors",
                          "CNN and diffusion inference, training throughput", fast_compile=False),
    "cold-start": Command("experiments.benchmarks.cold_start",
                          "a job's first plan and its compile seconds, on an empty cache"),
    "shard": Command("experiments.benchmarks.shard",
                     "scenes split across a device mesh give the unsharded trials"),
    "breakdown": Command("experiments.benchmarks.breakdown",
                         "a job's wall time by stage and iteration, and its lane utilization"),
}


def _usage() -> str:
    width = max(map(len, COMMANDS))
    return "usage: python -m experiments.bench NAME [options]\n\n" + "\n".join(
        f"  {name:{width}}  {c.summary}" for name, c in COMMANDS.items())


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__.split("\n\n")[0] + "\n\n" + _usage())
        return 0
    name = argv[0]
    if name not in COMMANDS:
        raise SystemExit(f"error: unknown benchmark {name!r}; one of {', '.join(COMMANDS)}")
    command = COMMANDS[name]
    if command.fast_compile:  # before the module's imports start JAX's backend
        fast_gpu_compile()
    module = importlib.import_module(command.module)
    ap = argparse.ArgumentParser(prog=f"python -m experiments.bench {name}",
                                 description=module.__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    getattr(module, command.add)(ap)
    return getattr(module, command.run)(ap.parse_args(argv[1:]))


if __name__ == "__main__":
    raise SystemExit(main())
