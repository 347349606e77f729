"""Shipped predictor checkpoints: an orbax checkpoint of the parameters and a model.json.

    <dir>/model.json   {"kind": "cnn" | "diffusion", "config": ..., "domain", "shape", "metrics"}
    <dir>/params/      orbax StandardCheckpointer (the nnx.Param state as a pure dict)

`load_model` raises `CheckpointError` (a ValueError) naming the file and what is wrong: missing,
unreadable or corrupt, of another kind or grid, or with parameters of other shapes.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import logging
from pathlib import Path

import numpy as np
import orbax.checkpoint as ocp
from flax import nnx

from blindjax import resources
from blindjax.checkpointing import restore_here
from blindjax.occupancy.kinds import get_kind

REPO_ROOT = resources.SOURCE_ROOT
SHIPPED = resources.checkpoint_dir()  # the repository's results/checkpoints or a wheel's copy


@contextlib.contextmanager
def _quiet_orbax():
    """orbax logs every metadata-store open and close at INFO through absl (15 lines per
    load in a Hydra run, whose root logger is at INFO)."""
    log = logging.getLogger("absl")
    level = log.level
    log.setLevel(max(level, logging.WARNING))
    try:
        yield
    finally:
        log.setLevel(level)


class CheckpointError(ValueError):
    """A predictor checkpoint that cannot be used; the message names the file."""


def shipped_path(kind: str, domain: str) -> Path:
    """The checkpoint shipped for predictor `kind` and `domain`; CheckpointError naming the
    directory when there is none."""
    path = SHIPPED / kind / domain
    if not path.is_dir():
        raise CheckpointError(f"no shipped {kind} checkpoint at {path}; set "
                              f"{resources.CHECKPOINTS_ENV} to a directory holding "
                              f"{kind}/{domain}/, pass predictor.checkpoint=PATH, or train one "
                              f"with python -m experiments.train predictor={kind} domain={domain}")
    return path


# orbax files that change when the same parameters are stored again: timestamps, the directory
# written to, the device they were saved from
_NOT_WEIGHTS = frozenset({"_CHECKPOINT_METADATA", "commit_success.txt", "_sharding"})
_MODEL_KEYS = ("kind", "config", "domain", "shape")


def weights_digest(path) -> str:
    """sha256 of a checkpoint's model (model.json's kind, config, domain and shape, not its
    metrics) and its stored parameters (params/, without orbax's timestamps, path and devices):
    which weights a job ran with, so a resumed job refuses other weights and a table names each
    row's model. CheckpointError naming the directory when it holds no model or parameters."""
    path = Path(path).resolve()
    try:
        meta = json.loads((path / "model.json").read_text())
        model = {k: meta.get(k) for k in _MODEL_KEYS}
    except (OSError, ValueError, AttributeError) as err:
        raise CheckpointError(f"predictor checkpoint {path / 'model.json'} is missing or "
                              f"corrupt: {err}") from err
    params = path / "params"
    files = sorted(f for f in params.rglob("*") if f.is_file() and f.name not in _NOT_WEIGHTS)
    if not files:
        raise CheckpointError(f"predictor checkpoint {params} holds no parameters")
    digest = hashlib.sha256(json.dumps(model, sort_keys=True).encode())
    for f in files:
        digest.update(f.relative_to(params).as_posix().encode() + b"\0")
        digest.update(f.read_bytes())
    return digest.hexdigest()


def checkpoint_path(kind: str, domain: str, checkpoint=None) -> Path:
    """A predictor's checkpoint directory: `checkpoint` (its config's), else the shipped one."""
    return Path(checkpoint) if checkpoint is not None else shipped_path(kind, domain)


def config_to_json(kind: str, config) -> dict:
    return dataclasses.asdict(config)


def config_from_json(kind: str, d: dict):
    return get_kind(kind).from_json(d)


def build(kind: str, config, seed: int = 0):
    """A fresh model of `kind` (`occupancy.kinds`)."""
    return get_kind(kind).build(config, seed)


def save_model(path, kind: str, config, model, *, domain: str, shape, metrics=None) -> None:
    """Write `model`'s parameters and description to directory `path` (replacing it)."""
    path = Path(path).resolve()
    path.mkdir(parents=True, exist_ok=True)
    pure = nnx.state(model, nnx.Param).to_pure_dict()
    with _quiet_orbax(), ocp.StandardCheckpointer() as ckpt:
        ckpt.save(path / "params", pure, force=True)
    meta = {"kind": kind, "config": config_to_json(kind, config), "domain": domain,
            "shape": list(shape), "metrics": metrics or {}}
    (path / "model.json").write_text(json.dumps(meta, indent=1))


def load_model(path, kind: str, domain: str | None = None, shape=None):
    """(model, meta) from checkpoint directory `path`; CheckpointError naming the file when it
    is missing, corrupt, of another kind, domain or grid, or its parameters do not fit."""
    path = Path(path).resolve()
    meta_file = path / "model.json"
    if not meta_file.is_file():
        raise CheckpointError(f"predictor checkpoint {meta_file} is missing (train one with "
                              f"python -m experiments.train predictor={kind} domain=...)")
    try:
        meta = json.loads(meta_file.read_text())
        found = meta.get("kind")
    except (ValueError, AttributeError) as err:
        raise CheckpointError(f"predictor checkpoint {meta_file} is corrupt: {err}") from err
    if found != kind:
        raise CheckpointError(f"predictor checkpoint {meta_file} holds a {found!r} model, "
                              f"not {kind!r}")
    try:
        config = config_from_json(kind, meta["config"])
    except (ValueError, KeyError, TypeError) as err:
        raise CheckpointError(f"predictor checkpoint {meta_file} is corrupt: {err}") from err
    if domain is not None and meta.get("domain") != domain:
        raise CheckpointError(f"predictor checkpoint {meta_file} was trained on domain "
                              f"{meta.get('domain')!r}, not {domain!r}")
    if shape is not None and tuple(meta.get("shape", ())) != tuple(shape):
        raise CheckpointError(f"predictor checkpoint {meta_file} is for grids "
                              f"{tuple(meta.get('shape', ()))}, not {tuple(shape)}")
    # The parameters' shapes without initializing them (a full init took 84 s on the 2-core
    # CPU for the shipped U-Net); the restored values then fill the abstract model.
    model = nnx.eval_shape(lambda: build(kind, config))
    state = nnx.state(model, nnx.Param)
    want = state.to_pure_dict()
    params_dir = path / "params"
    try:
        with _quiet_orbax():
            got = restore_here(params_dir)
    except Exception as err:  # orbax raises many types for a damaged directory
        raise CheckpointError(f"predictor checkpoint {params_dir} is missing or corrupt: "
                              f"{type(err).__name__}: {err}") from err
    nnx.replace_by_pure_dict(state, _align(params_dir, want, got))
    nnx.update(model, state)
    return model, meta


def _align(where: Path, want, got, prefix: str = ""):
    """`got` with `want`'s keys (orbax stores nnx.List indices as strings) after checking
    that it has exactly `want`'s keys and array shapes; CheckpointError naming the first
    parameter that differs."""
    if not isinstance(want, dict):
        if tuple(np.shape(got)) != tuple(np.shape(want)):
            raise CheckpointError(f"predictor checkpoint {where}: parameter {prefix} has shape "
                                  f"{tuple(np.shape(got))}, the model needs "
                                  f"{tuple(np.shape(want))}")
        return np.asarray(got)
    if not isinstance(got, dict):
        raise CheckpointError(f"predictor checkpoint {where}: {prefix or 'the root'} is not a "
                              f"group of parameters")
    by_name = {str(k): v for k, v in got.items()}
    extra = set(by_name) - {str(k) for k in want}
    if extra:
        raise CheckpointError(f"predictor checkpoint {where} has parameter(s) the model lacks: "
                              f"{', '.join(f'{prefix}/{k}' for k in sorted(extra))}")
    out = {}
    for key, sub in want.items():
        name = f"{prefix}/{key}"
        if str(key) not in by_name:
            raise CheckpointError(f"predictor checkpoint {where} lacks parameter {name}")
        out[key] = _align(where, sub, by_name[str(key)], name)
    return out
