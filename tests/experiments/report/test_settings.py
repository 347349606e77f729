"""The settings note, from the jobs' store_meta.json."""

import copy
import json

import pytest
from synthetic_trials import TRIALS, rows_of

from blindjax.occupancy import checkpoint as ckpt
from experiments import tables
from experiments.report import load_trials, settings_note
from experiments.runner.store import TrialStore

# store_meta.json as experiments.runner.store writes it now (resume_key of a RunSpec) ...
NEW_META = {
    "seed": 0, "domain": "pipes",
    "loop": {"max_iters": 20, "plan_timeout_s": 5.0, "eps": 2.0, "pop_batch": 64,
             "capacity": 65536, "path_max": 512, "n_kappa": 20, "kappa_capacity": 128,
             "resolution": None, "plan_max_expansions": None, "compact_to": 8,
             "contact_mark": "estimate", "contact_mark_radius_m": 0.0, "first_link": "true",
             "cost": {"planner": "chs", "alpha": 10.0, "beta": 1.0, "cmax_delta": 0.3,
                      "cmax_metric": "euclidean", "cmax_cost": "inverse",
                      "cmax_penalty": 100.0}},
    "backend": {"name": "geometric", "config": {"joint_speed": 0.3, "timing": "physical"}},
    "contact": {"name": "oracle", "config": {"noise_m": 0.03}},
    "predictor": {"name": "none", "config": {}},
}
# ... and in the older, flatter layout of results/tables/table1_v1/sweep (no contact section, no
# compact_to, contact_mark, first_link, timing, cmax_metric or cmax_cost).
OLD_META = {
    "seed": 0, "domain": {"name": "shelf"}, "loop": {"max_iters": 20, "plan_timeout_s": 5.0},
    "backend": {"contact_noise_m": 0.03, "joint_speed": 0.3, "name": "geometric"},
    "planner": {"name": "cmax", "capacity": 524288, "cmax_delta": 3, "pop_batch": 256},
    "predictor": {"name": "cnn"},
}


def job_with_meta(job, variant, meta, seed_offset=0):
    TrialStore(job).append(rows_of(variant, seed_offset=seed_offset))
    if meta is not None:
        (job / "store_meta.json").write_text(json.dumps(meta), encoding="utf-8")
    return job


def meta_with(**loop):
    meta = copy.deepcopy(NEW_META)
    meta["loop"].update(loop)
    return meta


def test_settings_note_shared_once_then_what_differs(tmp_path, capsys):
    job_with_meta(tmp_path / "a", ("chs", "none", "pipes"), meta_with(plan_max_expansions=None))
    job_with_meta(tmp_path / "b", ("cmax", "cnn", "shelf"), meta_with(plan_max_expansions=200000))
    note = settings_note(load_trials([tmp_path]))
    assert note == [
        ("All rows", [("pop_batch", "64"), ("capacity", "65536"), ("compact_to", "8"),
                      ("contact mark", "estimate (radius 0 m)"), ("first_link", "true"),
                      ("backend", "geometric (timing physical)"),
                      ("contact", "oracle (noise 0.03 m)")]),
        ("All CMAX rows", [("CMAX delta", "0.3"), ("CMAX metric", "euclidean"),
                           ("CMAX cost", "inverse")]),
        ("All rows with a predictor", [("β (c_W weight)", "1")]),
        ("All rows with a learned predictor", [("weights", "not recorded")]),
        ("CHS, Pipes", [("plan budget", "wall clock 5 s")]),
        ("CMAX + CNN, Shelf", [("plan budget", "2e5 expansions per plan call (deterministic)")]),
    ]

    out = tmp_path / "t"
    assert tables.main([str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(out)]) == 0
    md = out.with_suffix(".md").read_text(encoding="utf-8")
    assert md.endswith(
        "\n*Settings:*\n\n"
        "- **All rows:** pop_batch: 64; capacity: 65536; compact_to: 8; contact mark: estimate "
        "(radius 0 m); first_link: true; backend: geometric (timing physical); contact: oracle "
        "(noise 0.03 m)\n"
        "- **All CMAX rows:** CMAX delta: 0.3; CMAX metric: euclidean; CMAX cost: inverse\n"
        "- **All rows with a predictor:** β (c_W weight): 1\n"
        "- **All rows with a learned predictor:** weights: not recorded\n"
        "- **CHS, Pipes:** plan budget: wall clock 5 s\n"
        "- **CMAX + CNN, Shelf:** plan budget: 2e5 expansions per plan call (deterministic)\n")
    assert md in capsys.readouterr().out
    tex = out.with_suffix(".tex").read_text(encoding="utf-8")
    assert (r"\par{\footnotesize Settings. \textit{All rows:} pop\_batch: 64; capacity: 65536; "
            r"compact\_to: 8; ") in tex
    assert (r"weights: not recorded \newline \textit{CHS, Pipes:} plan budget: wall clock 5 s "
            r"\newline \textit{CMAX + CNN, Shelf:} plan budget: 2e5 expansions per plan call "
            r"(deterministic)}" + "\n" + r"\end{table*}") in tex


def test_settings_note_old_and_missing_meta(tmp_path):
    """An old-style meta gives what it holds (in its old places) and 'not recorded' for the
    rest; a job without store_meta.json records nothing."""
    job_with_meta(tmp_path / "new", ("chs", "none", "pipes"),
                  meta_with(pop_batch=256, capacity=524288))
    job_with_meta(tmp_path / "old", ("cmax", "cnn", "shelf"), OLD_META)
    assert settings_note(load_trials([tmp_path])) == [
        ("All rows", [("plan budget", "wall clock 5 s"), ("pop_batch", "256"),
                      ("capacity", "524288")]),
        ("All CMAX rows", [("CMAX delta", "3"), ("CMAX metric", "not recorded"),
                           ("CMAX cost", "not recorded")]),
        ("All rows with a predictor", [("β (c_W weight)", "not recorded")]),
        ("All rows with a learned predictor", [("weights", "not recorded")]),
        ("CHS, Pipes", [("compact_to", "8"), ("contact mark", "estimate (radius 0 m)"),
                        ("first_link", "true"), ("backend", "geometric (timing physical)"),
                        ("contact", "oracle (noise 0.03 m)")]),
        ("CMAX + CNN, Shelf", [("compact_to", "not recorded"), ("contact mark", "not recorded"),
                               ("first_link", "not recorded"), ("backend", "geometric"),
                               ("contact", "not recorded (noise 0.03 m)")]),
    ]

    bare = job_with_meta(tmp_path / "bare" / "job", ("wunknown", "none", "pipes"), None)
    assert settings_note(load_trials([bare])) == [
        ("All rows", [(title, "not recorded") for title in (
            "plan budget", "pop_batch", "capacity", "compact_to", "contact mark", "first_link",
            "backend", "contact")]),
    ]


def test_settings_note_joins_the_jobs_of_one_row(tmp_path):
    job_with_meta(tmp_path / "a", ("chs", "none", "pipes"), meta_with(pop_batch=64))
    job_with_meta(tmp_path / "a2", ("chs", "none", "pipes"), meta_with(pop_batch=128),
                  seed_offset=100)
    job_with_meta(tmp_path / "b", ("wunknown", "none", "pipes"), meta_with(pop_batch=64))
    note = dict(settings_note(load_trials([tmp_path])))
    assert note["CHS, Pipes"] == [("pop_batch", "128 / 64")]
    assert note["Ŵ (no pred), Pipes"] == [("pop_batch", "64")]


def test_settings_note_names_each_rows_weights_against_the_shipped_ones(tmp_path):
    shipped = ckpt.weights_digest(ckpt.shipped_path("cnn", "pipes"))
    for name, row, beta, digest in [("a", ("chs", "cnn", "pipes"), 3.0, shipped),
                                    ("b", ("cmax", "cnn", "pipes"), 1.0, "0123456789abcdef"),
                                    ("c", ("chs", "none", "pipes"), 1.0, None)]:
        meta = copy.deepcopy(NEW_META)
        meta["planner"] = {"name": row[0], "config": {"beta": beta}}
        meta["predictor"] = {"name": row[1], "config": {"checkpoint": None}}
        if digest:
            meta["predictor"]["weights_sha256"] = digest
        TrialStore(tmp_path / name).append(rows_of(row, trials={row: TRIALS[("chs", "none",
                                                                             "pipes")]}))
        (tmp_path / name / "store_meta.json").write_text(json.dumps(meta), encoding="utf-8")
    note = dict(settings_note(load_trials([tmp_path])))
    assert note["CHS + CNN, Pipes"] == [("β (c_W weight)", "3"),
                                        ("weights", f"{shipped[:12]} (shipped)")]
    assert note["CMAX + CNN, Pipes"] == [
        ("β (c_W weight)", "1"),
        ("weights", f"0123456789ab (not the shipped cnn/pipes, {shipped[:12]})")]
    assert "CHS, Pipes" not in note  # no predictor: neither β nor weights


def test_settings_note_refuses_a_broken_meta(tmp_path):
    job = job_with_meta(tmp_path / "a", ("chs", "none", "pipes"), None)
    (job / "store_meta.json").write_text("{not json", encoding="utf-8")
    with pytest.raises(ValueError, match=r"store_meta.json is not valid JSON"):
        settings_note(load_trials([job]))

