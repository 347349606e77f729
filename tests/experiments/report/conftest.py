"""The report tests' sweep of synthetic trials."""

import pytest
from synthetic_trials import TRIALS, rows_of

from experiments.runner.store import TrialStore


@pytest.fixture
def sweep(tmp_path):
    """A sweep directory with one job directory per variant, nested like Hydra's."""
    root = tmp_path / "multirun" / "2026-12-13_10-00-00"
    for planner, predictor, domain in TRIALS:
        job = root / f"domain={domain},planner={planner},predictor={predictor}"
        store = TrialStore(job)
        rows = rows_of((planner, predictor, domain))
        store.append(rows[:1])  # two batches per job where possible
        if rows[1:]:
            store.append(rows[1:])
    return root

