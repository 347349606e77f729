"""experiments.contact_eval: its synthetic known-free sweep against a brute-force count, the
variants, and a tiny end-to-end run that writes its JSON and figure."""

import json

import jax
import numpy as np
import pytest

import blindjax.robot as R
from blindjax.contact import link_estimator as le
from blindjax.contact.cpf import CPFConfig
from blindjax.world import VoxelGrid
from experiments import contact_eval as ce

ROBOT = R.ur10e()
SURFACE = jax.jit(R.surface_points)


def test_swept_known_free_matches_a_brute_force_sweep():
    grid = VoxelGrid.create((-1.5, -1.5, -1.2), (30, 30, 26), 0.1)
    data = le.synthetic_contacts(ROBOT, 2, 4)
    for i in range(2):
        q, qd, point = (np.asarray(x[i], np.float64) for x in (data.q, data.qd, data.point))
        got = np.asarray(ce.swept_known_free(ROBOT, grid, data.q[i], data.qd[i], data.point[i]))
        want = np.zeros(grid.shape, bool)
        origin = np.asarray(grid.origin, np.float64)
        for d in ce.SWEEP_RAD:
            pts = np.asarray(SURFACE(ROBOT, (q - d * qd / np.linalg.norm(qd))
                                              .astype(np.float32))[0], np.float64)
            idx = np.floor((pts - origin) / grid.voxel_size).astype(int)
            inside = np.all((idx >= 0) & (idx < np.asarray(grid.shape)), axis=1)
            want[tuple(idx[inside].T)] = True
        centers = origin + (np.stack(np.meshgrid(*[np.arange(n) for n in grid.shape],
                                                 indexing="ij"), -1) + 0.5) * grid.voxel_size
        want &= np.linalg.norm(centers - point, axis=-1) > ce.CLEAR_M
        # float32 points on a voxel face may fall either side: allow a handful of voxels
        assert np.sum(got != want) <= 3, np.sum(got != want)
        assert want.sum() > 50


def test_variants_switch_exactly_their_refinements():
    base = CPFConfig()
    assert set(ce.VARIANTS) == {"all", "none", "admissible only", "unexplored only",
                                "link_estimator only"}
    for name, on in ce.VARIANTS.items():
        config = ce.variant_config(base, on)
        for r in ce.REFINEMENTS:
            assert getattr(config, r) == (r in on), (name, r)


@pytest.mark.slow  # ~40 s on 2 CPU cores: two localizers compile
def test_a_tiny_synthetic_run_writes_its_record_and_figure(tmp_path):
    record = ce.run("synthetic", contacts=6, seed=1, batch=3, particles=32, out=tmp_path,
                    variants=("all", "none"))
    files = sorted(p.name for p in tmp_path.iterdir())
    assert len(files) == 2 and files[0].endswith(".json") and files[1].endswith(".png")
    saved = json.loads((tmp_path / files[0]).read_text())
    assert saved["contacts"] == 6 and saved["source"] == "synthetic"
    for name in ("all", "none"):
        v = saved["variants"][name]
        assert v["n"] == 6 and 0 <= v["within_2cm"] <= v["within_4cm"] <= 1
        assert v["median_error_m"] >= 0
    assert saved["variants"]["gain_points"] == pytest.approx(
        100 * (saved["variants"]["all"]["within_4cm"] - saved["variants"]["none"]["within_4cm"]),
        abs=0.05)
    assert record["device"] == saved["device"]
    for name in ("exhaustive none", "exhaustive all"):  # the brute-force reference rows
        assert saved["variants"][name]["n"] == 6
    jax.clear_caches()
