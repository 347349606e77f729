"""Record (or recompute) the trials that pin the loop's results across refactors.

    python -m tests.regression.record_trials            # rewrite tests/regression/trials_*.json

Eight scenes of each of pipes and shelf, solved by CHS and by Ŵ_unknown (no predictor, the
geometric backend, the oracle contact estimate), with settings under which no wall clock can
bind: a 600 s planning timeout that no plan reaches on a 2-core CPU (the node table, 2^16
slots at 64 pops per step, fills long before: hard plans end deterministically as a full
table), and 4 iterations at most. What a trial then holds depends only on the code, never on the machine's
load. The JSON files were recorded with this script at commit 77dde02 (before the stages were
made pluggable), where a full node table was still labelled `plan_timeout`. Settings whose
defaults changed since are pinned back to 77dde02's behaviour by LEGACY (appended after that
commit: rerunning this script there needs LEGACY emptied).
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import pyarrow.parquet as pq
from hydra import compose, initialize_config_dir

HERE = Path(__file__).resolve().parent
CASES = [("pipes", "chs"), ("pipes", "wunknown"), ("shelf", "chs"), ("shelf", "wunknown")]
OVERRIDES = ["~experiment", "n_scenes=8", "batch_size=8", "seed=11", "loop.max_iters=4",
             "loop.plan_timeout_s=600"]  # and the default node table: 2^16 slots, 64 pops a step
# What reproduces 77dde02 where a later default differs (that commit had no such key).
LEGACY = ["loop.contact_mark=snapped", "domain.preset=v1"]
TIMING = ("plan_s", "plan_wall_s", "exec_s", "pred_s", "contact_s", "total_s", "batch_wall_s", "n_devices")
FLOAT_COLUMNS = ("path_length",)


def compute(domain: str, planner: str, n_scenes: int = 8) -> list[dict]:
    """The trial rows of one case (its first n_scenes scenes; a scene's trial does not depend
    on the batch it runs in), sorted by scene index, without the timing columns."""
    from experiments.runner.config import CONFIG_DIR, to_spec
    from experiments.runner.job import run_job

    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("config", overrides=OVERRIDES + LEGACY + [
            f"domain={domain}", f"planner={planner}", "devices=1", f"n_scenes={n_scenes}",
            f"batch_size={n_scenes}"])
    with tempfile.TemporaryDirectory() as out:
        run_job(to_spec(cfg, output_dir=out), progress=False)
        rows = pq.read_table(Path(out) / "trials.parquet").to_pylist()
    rows = [{k: v for k, v in r.items() if k not in TIMING} for r in rows]
    return sorted(rows, key=lambda r: r["scene_index"])


def path(domain: str, planner: str) -> Path:
    return HERE / f"trials_{domain}_{planner}.json"


def main() -> None:
    for domain, planner in CASES:
        rows = compute(domain, planner)
        path(domain, planner).write_text(json.dumps(rows, indent=1) + "\n")
        print(domain, planner, [(r["success"], r["num_iters"], r["failure"]) for r in rows],
              file=sys.stderr)


if __name__ == "__main__":
    main()
