"""How the entry points compile: XLA's fast-compile default on a GPU, and a log of compile time.

XLA's GPU autotuner times candidate kernels for every fusion it compiles. For the planner's
search loop that cost minutes a variant on a cold H200 (2026-12-24: 82 s for the first plan with
a hypothesis set, "Very slow compile" for one fusion at 200 scenes), against seconds with
`--xla_gpu_autotune_level=0`. `fast_gpu_compile()` adds that flag to `XLA_FLAGS` unless the
user's own `XLA_FLAGS` already sets an autotune level, so

    XLA_FLAGS=--xla_gpu_autotune_level=4 python -m experiments.run ...

turns the autotuner back on (4 is XLA's default). It must run before JAX creates its backend
(any device use), which is why the entry points call it at import. The flag is read by the GPU
backend only: a CPU run compiles and computes the same with or without it.

`CompileLog` collects JAX's compile events (`jax.monitoring`): seconds spent tracing, lowering
and compiling, per jitted function, so a job can say where its cold start went.
"""

from __future__ import annotations

import os
import time
from collections import defaultdict

import jax

AUTOTUNE_FLAG = "--xla_gpu_autotune_level"
FAST_LEVEL = 0
CACHE_EVENTS = {"/jax/compilation_cache/cache_hits": "cache_hits",
                "/jax/compilation_cache/cache_misses": "cache_misses"}
EVENTS = {
    "/jax/core/compile/backend_compile_duration": "compile_s",   # XLA (cache lookups included)
    "/jax/core/compile/jaxpr_trace_duration": "trace_s",
    "/jax/core/compile/jaxpr_to_mlir_module_duration": "lower_s",
}


def fast_gpu_compile(environ=None) -> bool:
    """Add `--xla_gpu_autotune_level=0` to XLA_FLAGS unless it names an autotune level.

    Returns whether the flag was added (False: the user's XLA_FLAGS decide).
    """
    environ = os.environ if environ is None else environ
    flags = environ.get("XLA_FLAGS", "")
    if AUTOTUNE_FLAG.lstrip("-") in flags:
        return False
    environ["XLA_FLAGS"] = f"{flags} {AUTOTUNE_FLAG}={FAST_LEVEL}".strip()
    return True


def autotune_level(environ=None) -> int:
    """The GPU autotune level XLA_FLAGS sets (XLA's default 4 when it names none)."""
    environ = os.environ if environ is None else environ
    for token in environ.get("XLA_FLAGS", "").split():
        key, _, value = token.partition("=")
        if key == AUTOTUNE_FLAG:
            return int(value)
    return 4


class CompileLog:
    """Compile events while it is open: `with CompileLog() as log: ...; log.summary()`.

    `mark(name)` records the seconds since the log opened (e.g. `first_plan_s`).
    """

    def __init__(self):
        self.t0 = time.perf_counter()
        self.events: list[tuple[str, str, float]] = []  # (kind, function, seconds)
        self.marks: dict[str, float] = {}
        self.cache = {name: 0 for name in CACHE_EVENTS.values()}

    def _count(self, event: str, **kwargs):
        name = CACHE_EVENTS.get(event)
        if name is not None:
            self.cache[name] += 1

    def _listen(self, event: str, duration: float, **kwargs):
        kind = EVENTS.get(event)
        if kind is not None:
            name = str(kwargs.get("fun_name", "?"))
            if name.startswith("jit(") and name.endswith(")"):
                name = name[4:-1]
            self.events.append((kind, name, float(duration)))

    def __enter__(self):
        self.t0 = time.perf_counter()
        jax.monitoring.register_event_duration_secs_listener(self._listen)
        jax.monitoring.register_event_listener(self._count)
        return self

    def __exit__(self, *exc):
        jax.monitoring.unregister_event_duration_listener(self._listen)
        jax.monitoring.unregister_event_listener(self._count)
        return False

    def mark(self, name: str) -> None:
        if name not in self.marks:
            self.marks[name] = time.perf_counter() - self.t0

    def summary(self) -> dict:
        """Totals per kind, the compiles per function (count, seconds, largest), the
        persistent cache's hits and misses (both 0 without a cache), the marks."""
        totals = {kind: 0.0 for kind in EVENTS.values()}
        per_fn: dict[str, list[float]] = defaultdict(list)
        for kind, fn, s in self.events:
            totals[kind] += s
            if kind == "compile_s":
                per_fn[fn].append(s)
        functions = {fn: {"n": len(v), "s": round(sum(v), 3), "max_s": round(max(v), 3)}
                     for fn, v in sorted(per_fn.items(), key=lambda kv: -sum(kv[1]))}
        return {**{k: round(v, 3) for k, v in totals.items()},
                "n_compiles": sum(len(v) for v in per_fn.values()), **self.cache,
                **{k: round(v, 3) for k, v in self.marks.items()},
                "wall_s": round(time.perf_counter() - self.t0, 3),
                "functions": functions}
