"""Metrics over the unknown voxels and the two baselines, against hand-computed values."""

import numpy as np
import pytest

from blindjax.occupancy.metrics import baselines, frequency_map, metrics


def test_metrics_count_only_unknown_voxels():
    x = np.array([[0.0, 0.5, 0.5, 0.5, 1.0]])
    y = np.array([[0.0, 1.0, 0.0, 1.0, 1.0]])
    p = np.array([[0.9, 0.8, 0.6, 0.2, 0.0]])  # known voxels (0 and 4) are ignored
    m = metrics(p, y, x)
    bce = -(np.log(0.8) + np.log(0.4) + np.log(0.2)) / 3
    assert m["bce"] == pytest.approx(bce)
    assert m["brier"] == pytest.approx((0.2 ** 2 + 0.6 ** 2 + 0.8 ** 2) / 3)
    assert m["iou"] == pytest.approx(1 / 3)  # pred {1, 2}, true {1, 3}
    assert m["voxels"] == 3


def test_partial_map_baseline_is_the_uninformed_half():
    x = np.full((2, 4), 0.5)
    y = np.array([[0, 1, 0, 0], [1, 1, 0, 0]], float)
    b = baselines(x, y, frequency_map(y))
    assert b["partial_map"]["bce"] == pytest.approx(np.log(2))
    assert b["partial_map"]["brier"] == pytest.approx(0.25)
    assert b["partial_map"]["iou"] == 0.0
    np.testing.assert_allclose(frequency_map(y), [0.5, 1.0, 0.0, 0.0])
    assert b["frequency"]["brier"] == pytest.approx(0.25 * 2 / 8)
