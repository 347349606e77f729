"""Metrics of occupancy estimates over the voxels a partial map leaves unknown, and the two
baselines a predictor must beat (the partial map itself; the training set's per-voxel
occupancy frequency).

Known voxels are re-imposed by the loop whatever a predictor says, so they are left out: every
metric averages over the voxels with partial map 0.5 only.
"""

from __future__ import annotations

import numpy as np

EPS = 1e-6


def metrics(estimate: np.ndarray, target: np.ndarray, partial_maps: np.ndarray) -> dict:
    """BCE, IoU at 0.5 (occupied = p > 0.5) and Brier score of estimates (n, X, Y, Z) in
    [0, 1] against binary targets, over the unknown voxels of `partial_maps`."""
    unknown = partial_maps == 0.5
    p = np.clip(np.asarray(estimate, np.float64)[unknown], EPS, 1.0 - EPS)
    y = np.asarray(target, np.float64)[unknown]
    bce = -np.mean(y * np.log(p) + (1.0 - y) * np.log(1.0 - p))
    pred, true = p > 0.5, y > 0.5
    union = np.sum(pred | true)
    iou = float(np.sum(pred & true) / union) if union else 1.0
    return {"bce": float(bce), "iou": iou, "brier": float(np.mean((p - y) ** 2)),
            "voxels": int(unknown.sum())}


def frequency_map(targets: np.ndarray) -> np.ndarray:
    """(X, Y, Z) per-voxel occupancy frequency of training targets (n, X, Y, Z)."""
    return np.asarray(targets, np.float64).mean(axis=0).astype(np.float32)


def baselines(partial_maps: np.ndarray, target: np.ndarray, frequency: np.ndarray) -> dict:
    """Metrics of the partial map (unknown = 0.5) and of the training-set frequency."""
    freq = np.broadcast_to(frequency, partial_maps.shape)
    return {"partial_map": metrics(partial_maps, target, partial_maps),
            "frequency": metrics(freq, target, partial_maps)}
