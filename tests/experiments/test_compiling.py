"""XLA's fast-compile default (it never overrides the user's flags) and the compile log."""

import json
import os
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import pytest

from experiments.runner import compiling

ROOT = Path(__file__).resolve().parents[2]


def test_the_fast_flag_is_added_beside_the_users_flags_and_never_over_their_level():
    env = {}
    assert compiling.fast_gpu_compile(env) and env["XLA_FLAGS"] == "--xla_gpu_autotune_level=0"
    assert compiling.autotune_level(env) == 0
    env = {"XLA_FLAGS": "--xla_dump_to=/tmp/x"}
    assert compiling.fast_gpu_compile(env)
    assert env["XLA_FLAGS"].split() == ["--xla_dump_to=/tmp/x", "--xla_gpu_autotune_level=0"]
    env = {"XLA_FLAGS": "--xla_gpu_autotune_level=4"}
    assert not compiling.fast_gpu_compile(env)
    assert env["XLA_FLAGS"] == "--xla_gpu_autotune_level=4" and compiling.autotune_level(env) == 4
    assert compiling.autotune_level({}) == 4  # XLA's own default


def test_the_entry_points_set_the_flag_before_anything_starts_jax():
    """blindjax's imports start JAX's backend, which reads XLA_FLAGS once: the entry points
    that plan import the default before anything else."""
    code = "import experiments.run, os; print(os.environ['XLA_FLAGS'])"
    env = dict(os.environ, XLA_FLAGS="--xla_cpu_enable_fast_math=false")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, check=True,
                         capture_output=True, text=True).stdout.split()
    assert out == ["--xla_cpu_enable_fast_math=false", "--xla_gpu_autotune_level=0"]
    for name in ("run", "choose_scenes", "contact_eval", "scene_stats"):
        lines = [ln for ln in (ROOT / "experiments" / f"{name}.py").read_text().splitlines()
                 if ln.startswith(("import ", "from ")) and "__future__" not in ln]
        assert lines[0].startswith("import experiments.runner.fast_compile"), name
    # gen_data does not plan and keeps the autotuner: without it, 4x fewer samples a second
    code = code.replace("experiments.run", "experiments.gen_data")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, check=True,
                         capture_output=True, text=True).stdout.split()
    assert out == ["--xla_cpu_enable_fast_math=false"]


def test_the_log_counts_compiles_per_function_and_marks():
    def double_it(x):
        return 2 * x

    f = jax.jit(double_it)
    with compiling.CompileLog() as log:
        f(jnp.ones(3)).block_until_ready()
        f(jnp.ones(4)).block_until_ready()  # a second shape: a second compile
        f(jnp.ones(4)).block_until_ready()  # cached in the process: none
        log.mark("done")
        log.mark("done")  # the first mark stays
    f(jnp.ones(5)).block_until_ready()  # closed: not counted
    s = log.summary()
    assert s["functions"]["double_it"]["n"] == 2
    assert s["compile_s"] >= s["functions"]["double_it"]["s"] > 0
    assert 0 < s["done"] <= s["wall_s"]
    json.dumps(s)  # the job's compile.json


def test_the_benchmarks_compile_fast_but_the_predictors_keep_the_autotuner(monkeypatch):
    """`bench` sets the flag per subcommand, before importing it; `predictors` is left to XLA's
    default (its convolutions may pay for the autotuner)."""
    from experiments import bench

    for name, want in (("predictors", ""), ("shard", "--xla_gpu_autotune_level=0")):
        monkeypatch.setenv("XLA_FLAGS", "")
        with pytest.raises(SystemExit) as done:
            bench.main([name, "--help"])
        assert done.value.code == 0 and os.environ["XLA_FLAGS"] == want, name
    with pytest.raises(SystemExit, match="unknown benchmark 'nope'; one of world, plan"):
        bench.main(["nope"])

