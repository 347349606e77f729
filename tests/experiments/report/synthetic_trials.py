"""Synthetic trials whose means are worked out by hand, shared by the report tests (a top-level
module: pytest's prepend import mode puts tests/experiments/report on sys.path)."""

import pyarrow.parquet as pq

from experiments.runner.store import TRIALS_FILE, validate_rows

# Per-trial (failure, num_iters, plan_s, plan_wall_s, exec_s, pred_s, total_s) of three
# variants; failure '' is a success.
TRIALS = {
    ("chs", "none", "pipes"): [
        ("", 3, 0.5, 1.0, 100.0, 0.0, 100.5),
        ("", 5, 1.5, 3.0, 200.0, 0.0, 201.5),
        ("max_iters", 20, 4.0, 8.0, 400.0, 0.0, 404.0),
        ("", 4, 2.0, 4.0, 300.0, 0.0, 302.0),
    ],
    ("cmax", "cnn", "shelf"): [
        ("plan_capacity", 20, 10.0, 20.0, 300.0, 2.0, 312.0),
        ("", 6, 2.0, 5.0, 100.0, 1.0, 103.0),
    ],
    ("wunknown", "none", "pipes"): [
        ("", 2, 0.25, 0.5, 50.0, 0.0, 50.25),
    ],
}
# Means computed by hand from TRIALS (failures included in every column); "plan_wall" is the
# mean of plan_wall_s, "iters_success" the mean num_iters of the successes alone (3, 5, 4 -> 4;
# 6; 2):
EXPECTED = {
    ("chs", "none", "pipes"):
        {"n": 4, "succ": 0.75, "iters": 8.0, "iters_success": 4.0, "plan": 2.0, "plan_wall": 4.0, "exec": 250.0,
         "pred": 0.0, "total": 252.0},
    ("cmax", "cnn", "shelf"):
        {"n": 2, "succ": 0.5, "iters": 13.0, "iters_success": 6.0, "plan": 6.0, "plan_wall": 12.5, "exec": 200.0,
         "pred": 1.5, "total": 207.5},
    ("wunknown", "none", "pipes"):
        {"n": 1, "succ": 1.0, "iters": 2.0, "iters_success": 2.0, "plan": 0.25, "plan_wall": 0.5, "exec": 50.0,
         "pred": 0.0, "total": 50.25},
}


def rows_of(variant, backend="geometric", seed_offset=0, trials=None):
    planner, predictor, domain = variant
    out = []
    for i, (failure, iters, plan, plan_wall, exe, pred, total) in enumerate(
            (trials or TRIALS)[variant]):
        out.append({
            "success": failure == "", "num_iters": iters, "plan_s": plan,
            "plan_wall_s": plan_wall, "exec_s": exe, "pred_s": pred, "total_s": total,
            "contact_s": 0.5 * (iters - 1),
            "num_contacts": iters - 1, "num_marked": iters - 1, "path_length": 1.0,
            "expansions": 1000,
            "failure": failure,
            "scene_seed": seed_offset + i, "scene_index": i, "domain": domain,
            "planner": planner, "predictor": predictor, "backend": backend,
            "batch_wall_s": 1.0, "n_devices": 1,
        })
    return out


def write_old_table(job, rows):
    """A job directory as written before plan_wall_s and contact_s: trials.parquet without them."""
    job.mkdir(parents=True)
    pq.write_table(validate_rows(rows).drop_columns(["plan_wall_s", "contact_s", "num_marked"]),
                   job / TRIALS_FILE)

