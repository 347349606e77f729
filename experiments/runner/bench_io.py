"""What every benchmark writes: results/bench/<what>_<device>.json naming the device, the jax
version and the backend; and how it times (median of repeats after a warm-up, synchronised)."""

from __future__ import annotations

import json
import platform
import re
import time
from pathlib import Path

import jax
import numpy as np

OUT = Path("results/bench")


def device_name() -> str:
    d = jax.devices()[0]
    if d.platform == "cpu":
        return f"cpu: {platform.processor() or platform.machine()} ({jax.device_count()} device)"
    return d.device_kind


def slug(name: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", name.lower()).strip("-")[:40]


def timed(fn, *args, repeats: int = 5) -> float:
    """Median seconds of `repeats` calls after one warm-up (synchronised on the outputs)."""
    jax.block_until_ready(fn(*args))
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - t)
    return float(np.median(times))


def write_bench(what: str, record: dict, echo: bool = True) -> Path:
    record = dict(record, device=device_name(), jax=jax.__version__,
                  backend=jax.default_backend(), date=time.strftime("%Y-%m-%d %H:%M:%S"))
    OUT.mkdir(parents=True, exist_ok=True)
    path = OUT / f"{what}_{slug(device_name())}.json"
    path.write_text(json.dumps(record, indent=2) + "\n")
    if echo:
        print(json.dumps(record, indent=2))
    return path
