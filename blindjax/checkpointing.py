"""Orbax checkpoints that load on whatever machine reads them.

orbax records each array's sharding (device and platform) in the checkpoint's metadata and, by
default, restores onto that topology: a checkpoint written on a CPU then fails on a GPU machine
("Topology mismatch detected", measured with orbax-checkpoint 0.12.4 on an H100) and a GPU-made
one fails on a CPU. `restore_here` asks for every array on this process's default device
instead.
"""

from __future__ import annotations

from pathlib import Path

import jax
import orbax.checkpoint as ocp


def restore_here(path: str | Path, target=None):
    """The StandardCheckpointer tree at `path`, every array on `jax.devices()[0]`.

    target: a tree of arrays or ShapeDtypeStructs giving the structure, shapes and dtypes (e.g.
    an abstract nnx state); None takes them from the checkpoint's own metadata.
    """
    sharding = jax.sharding.SingleDeviceSharding(jax.devices()[0])
    with ocp.StandardCheckpointer() as ckpt:
        if target is None:
            meta = ckpt.metadata(Path(path))
            meta = getattr(meta, "item_metadata", meta)
            target = getattr(meta, "tree", meta)
        abstract = jax.tree.map(
            lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=sharding), target)
        return ckpt.restore(Path(path), abstract)
