"""experiments.calibrate: the per-domain candidate settings and the pick over committed CPU
calibration trials. Reference: success and iterations read straight from the trials' parquet
files with pyarrow, and the issue's score formula written out here."""

from pathlib import Path

import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest

from experiments import calibrate

CPU = Path(__file__).resolve().parents[2] / "results" / "tables" / "calibration_cpu"
PAPER_CHS = {"pipes": (0.83, 11.15), "shelf": (0.52, 10.69)}


def _direct(job: Path) -> tuple[int, float, float]:
    t = pq.read_table(job / "trials.parquet")  # the merged trials (trials_parts/ repeat them)
    success = pc.mean(pc.cast(t.column("success"), "float64")).as_py()
    iters = pc.mean(pc.cast(t.column("num_iters"), "float64")).as_py()
    return t.num_rows, success, iters


def test_shelf_has_its_own_setting_and_pipes_does_not():
    assert "t4" in calibrate.settings_of("shelf") and "t4" not in calibrate.settings_of("pipes")
    assert "domain.min_objects=9" in calibrate.overrides("t4", "shelf")
    with pytest.raises(SystemExit, match="unknown setting 't4' of pipes: one of t1, t2, t3"):
        calibrate.overrides("t4", "pipes")
    assert calibrate.order_of("shelf")[-1] == "t4"


def test_todo_lists_every_setting_of_an_empty_sweep(tmp_path):
    stages = calibrate.todo(tmp_path, "calibration", ["chs"], calibration_scenes=4)
    assert len(stages) == 3 + 4
    assert [s.split(":")[0] for s in stages if s.startswith("shelf")][-1] == "shelf/chs@t4"
    assert calibrate.todo(tmp_path, "rows", ["chs"]) == []  # not calibrated: no rows


def test_pick_matches_the_trials_and_the_score_formula():
    result = calibrate.pick(CPU, scenes=24)
    for domain, r in result.items():
        ref_s, ref_i = PAPER_CHS[domain]
        best = None
        for row in r["settings"]:
            job = CPU / f"{domain}-chs-{row['tag']}"
            if not job.is_dir():
                assert row["n"] == 0 and not row["complete"]
                continue
            n, success, iters = _direct(job)
            score = abs(success - ref_s) / 0.10 + abs(iters - ref_i) / (0.25 * ref_i)
            assert row["n"] == n and row["success"] == pytest.approx(success)
            assert row["score"] == pytest.approx(score)
            if n >= 24 and (best is None or score < best[1]):
                best = (row["tag"], score)
        assert r["chosen"] == best[0]
    assert result["pipes"]["chosen"] == "t1"
