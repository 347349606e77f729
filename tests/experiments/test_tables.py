"""Table I rendering on a synthetic trial table whose means are worked out by hand."""

import copy
import json
import shutil
from dataclasses import replace as dataclasses_replace

import pyarrow.parquet as pq
import pytest

from experiments import tables
from experiments.runner.store import TRIALS_FILE, TrialStore, validate_rows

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


def test_summarize_matches_hand_computed_means(sweep):
    table = tables.load_trials([sweep])
    assert table.num_rows == 7
    cells = tables.summarize(table)
    assert set(cells) == set(EXPECTED)
    for key, want in EXPECTED.items():
        got = cells[key]
        assert got.n == want["n"]
        for metric in ("succ", "iters", "iters_success", "plan", "exec", "pred", "total"):
            assert getattr(got, metric) == pytest.approx(want[metric]), (key, metric)


def test_summarize_plan_wall_s(sweep):
    cells = tables.summarize(tables.load_trials([sweep]), plan_column="plan_wall_s")
    for key, want in EXPECTED.items():
        assert cells[key].plan == pytest.approx(want["plan_wall"]), key
        assert cells[key].total == pytest.approx(want["total"]), key  # total_s unchanged
    with pytest.raises(ValueError, match="plan_column"):
        tables.summarize(tables.load_trials([sweep]), plan_column="exec_s")


def test_contact_column_shows_the_localizer_time_before_total(sweep):
    cells = tables.summarize(tables.load_trials([sweep]))
    # contact_s = 0.5 (iters - 1) per trial: CHS pipes (2 + 4 + 19 + 3) / 4 * 0.5 = 3.5
    assert cells[("chs", "none", "pipes")].contact == pytest.approx(3.5)
    md = tables.render_markdown(cells, contact=True)
    head, _, chs = [line for line in md.splitlines() if line.startswith("|")][:3]
    assert "| Pred (s) | Contact Est. (s) | Total (s) | n | Shelf:" in head
    assert chs.startswith("| CHS | 0.75 | 8.00 | 4.00 | 2.00 | 250.00 | 0.00 | 3.50 | 252.00 | 4 |")
    assert "Contact Est." not in tables.render_markdown(cells)  # Table I's layout by default
    tex = tables.render_latex(cells, contact=True)
    assert r"\multicolumn{9}{c}" in tex and "Contact Est. (s)" in tex


def test_labels_follow_the_paper():
    assert [tables.label(*r) for r in tables.ROWS] == [
        "CHS", "CHS + CNN", "CHS + Diffusion", "CMAX", "CMAX + CNN", "CMAX + Diffusion",
        "Ŵ (no pred)", "Ŵ + CNN", "Ŵ + Diffusion"]


def test_markdown_layout(sweep):
    md = tables.render_markdown(tables.summarize(tables.load_trials([sweep])))
    lines = [line for line in md.splitlines() if line.startswith("|")]
    assert lines[0] == ("| Planner | Pipes: Succ. Rate | Num Iter. | Iter. (succ.) | Plan (s) | "
                        "Exec (s) | Pred (s) | Total (s) | n | Shelf: Succ. Rate | Num Iter. | "
                        "Iter. (succ.) | Plan (s) | Exec (s) | Pred (s) | Total (s) | n |")
    body = lines[2:]
    assert body == [
        ("| CHS | 0.75 | 8.00 | 4.00 | 2.00 | 250.00 | 0.00 | 252.00 | 4 "
         "| – | – | – | – | – | – | – | 0 |"),
        ("| CMAX + CNN | – | – | – | – | – | – | – | 0 | 0.50 | 13.00 | 6.00 | 6.00 | 200.00 | "
         "1.50 | 207.50 | 2 |"),
        ("| Ŵ (no pred) | 1.00 | 2.00 | 2.00 | 0.25 | 50.00 | 0.00 | 50.25 | 1 | – | – | – | – | – "
         "| – | – | 0 |"),
    ]
    assert "all n trials" in md and "failed trials are included" in md
    assert "divided equally among the scenes still active" in md
    assert md.endswith("\n\n*Note:* Plan (s) shows plan_s: the wall time of each batched plan "
                       "call divided among the scenes active in it. The per-trial latency (the "
                       "summed wall time of the plan calls a trial took part in) is "
                       "plan_wall_s.\n")


def test_markdown_plan_wall_s(sweep):
    cells = tables.summarize(tables.load_trials([sweep]), plan_column="plan_wall_s")
    md = tables.render_markdown(cells, plan_column="plan_wall_s")
    body = [line for line in md.splitlines() if line.startswith("|")][2:]
    assert body[0] == ("| CHS | 0.75 | 8.00 | 4.00 | 4.00 | 250.00 | 0.00 | 252.00 | 4 "
                       "| – | – | – | – | – | – | – | 0 |")
    assert body[1].endswith("| 0.50 | 13.00 | 6.00 | 12.50 | 200.00 | 1.50 | 207.50 | 2 |")
    note = md.splitlines()[-1]
    assert note.startswith("*Note:* Plan (s) shows plan_wall_s: per trial, the summed wall time")


def test_paper_values_beside_ours(sweep):
    md = tables.render_markdown(tables.summarize(tables.load_trials([sweep])), paper=True)
    body = [line for line in md.splitlines() if line.startswith("|")][2:]
    assert len(body) == 9  # every paper row, in the paper's order
    # Iter. (succ.) has no paper value: ours alone
    assert body[0].startswith("| CHS | 0.75 (0.83) | 8.00 (11.15) | 4.00 | 2.00 (0.48) | "
                              "250.00 (346.66) | 0.00 (0.00) | 252.00 (347.14) | 4 (200) | "
                              "– (0.52) | – (10.69) | – | – (12.55) |")
    assert body[1].startswith("| CHS + CNN | – (1.00) | – (5.76) | – | – (2.41) |")
    assert "parentheses are the paper's" in md


def test_latex_booktabs(sweep):
    tex = tables.render_latex(tables.summarize(tables.load_trials([sweep])))
    for piece in (r"\toprule", r"\cmidrule(lr){2-9}\cmidrule(lr){10-17}", r"\bottomrule",
                  r"\begin{tabular}{lrrrrrrrr|rrrrrrrr}",
                  r"\multicolumn{8}{c}{\textbf{Pipes (Valve Manipulation)}}",
                  r"& Num Iter. & Iter. (succ.) & Plan (s) &", r"& Total (s) & $n$ \\"):
        assert piece in tex
    rows = [line for line in tex.splitlines() if line.endswith(r"\\") and "&" in line][2:]
    assert rows[0] == r"CHS & 0.75 & 8.00 & 4.00 & 2.00 & 250.00 & 0.00 & 252.00 & 4 & -- & -- " \
                      r"& -- & -- & -- & -- & -- & 0 \\"
    assert rows[2].startswith(r"$\hat{W}_{\text{unknown}}$ (no pred) & 1.00")
    # a rule between planner families, as in the paper
    assert tex.count(r"\midrule") == 1 + 2
    assert (r"\end{tabular}" + "\n" + r"\par\smallskip{\footnotesize Note: Plan (s) shows "
            r"plan\_s: ") in tex
    assert r"is plan\_wall\_s.}" + "\n" + r"\end{table*}" in tex


def test_cli_writes_markdown_latex_png(sweep, tmp_path, capsys):
    out = tmp_path / "results" / "tables" / "table1"
    assert tables.main([str(sweep), "--out", str(out), "--paper"]) == 0
    for suffix in (".md", ".tex"):
        assert (out.parent / ("table1" + suffix)).read_text(encoding="utf-8")
    png = (out.parent / "table1.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    assert "| CHS | 0.75 (0.83)" in capsys.readouterr().out

    assert tables.main([str(sweep), "--out", str(out), "--plan-column", "plan_wall_s"]) == 0
    md = (out.parent / "table1.md").read_text(encoding="utf-8")
    assert "| CHS | 0.75 | 8.00 | 4.00 | 4.00 | 250.00 |" in md
    assert "Plan (s) shows plan_wall_s" in md
    tex = (out.parent / "table1.tex").read_text(encoding="utf-8")
    assert r"Plan (s) shows plan\_wall\_s" in tex
    capsys.readouterr()
    with pytest.raises(SystemExit):
        tables.main([str(sweep), "--plan-column", "exec_s"])
    assert "invalid choice" in capsys.readouterr().err


def test_tables_without_plan_wall_s(tmp_path, capsys):
    """Trial tables written before plan_wall_s: plan_s renders, plan_wall_s is refused."""
    old = tmp_path / "old"
    write_old_table(old / "pipes-chs", rows_of(("chs", "none", "pipes")))
    table = tables.load_trials([old])
    assert table.column("plan_wall_s").null_count == 4
    cells = tables.summarize(table)
    assert cells[("chs", "none", "pipes")].plan == pytest.approx(2.0)
    out = tmp_path / "t"
    assert tables.main([str(old), "--out", str(out), "--paper"]) == 0
    assert "| CHS | 0.75 (0.83) | 8.00 (11.15) | 4.00 | 2.00 (0.48) |" in capsys.readouterr().out
    assert tables.main([str(old), "--out", str(out), "--plan-column", "plan_wall_s"]) == 1
    assert "no trial has plan_wall_s" in capsys.readouterr().err

    # Pooled with newer tables, a cell of old trials has no plan_wall_s mean.
    new = tmp_path / "new"
    TrialStore(new).append(rows_of(("cmax", "cnn", "shelf")))
    cells = tables.summarize(tables.load_trials([old, new]), plan_column="plan_wall_s")
    assert cells[("cmax", "cnn", "shelf")].plan == pytest.approx(12.5)
    md = tables.render_markdown(cells, plan_column="plan_wall_s")
    assert "| CHS | 0.75 | 8.00 | 4.00 | – | 250.00 |" in md


def test_cli_default_output_is_beside_the_trials(sweep, monkeypatch, tmp_path):
    """Without --out the table goes into the (first) directory given, never into the shipped
    results/tables of the working directory."""
    monkeypatch.chdir(tmp_path)
    assert tables.main([str(sweep)]) == 0
    assert (sweep / "table1.md").read_text(encoding="utf-8").count("| CHS |") == 1
    assert not (tmp_path / "results").exists()


def test_several_directories_pool_and_duplicates_are_refused(sweep, tmp_path):
    extra = tmp_path / "extra"
    TrialStore(extra).append(rows_of(("chs", "none", "pipes"), seed_offset=100))
    cells = tables.summarize(tables.load_trials([sweep, extra]))
    assert cells[("chs", "none", "pipes")].n == 8
    assert cells[("chs", "none", "pipes")].succ == pytest.approx(0.75)

    again = tmp_path / "again"
    shutil.copytree(sweep / "domain=pipes,planner=chs,predictor=none", again)
    with pytest.raises(ValueError, match="is in both"):
        tables.load_trials([sweep, again])


def test_mixed_backends_need_a_choice(sweep, tmp_path):
    other = tmp_path / "mjx"
    TrialStore(other).append(rows_of(("chs", "none", "pipes"), backend="mjx"))
    table = tables.load_trials([sweep, other])
    with pytest.raises(ValueError, match="--backend"):
        tables.summarize(table)
    assert tables.summarize(table, backend="mjx")[("chs", "none", "pipes")].n == 4
    assert tables.summarize(table, backend="geometric")[("chs", "none", "pipes")].n == 4


def test_no_trials_is_an_error(tmp_path, capsys):
    assert tables.main([str(tmp_path), "--out", str(tmp_path / "t")]) == 1
    assert "no trials found" in capsys.readouterr().err


def test_iters_success_of_a_cell_without_success(tmp_path):
    """A cell whose trials all failed has no success-only mean: None, shown as '–'."""
    failed = {("cmax", "none", "pipes"): [
        ("max_iters", 20, 1.0, 1.0, 10.0, 0.0, 11.0),
        ("plan_capacity", 7, 3.0, 3.0, 30.0, 0.0, 33.0),
    ]}
    TrialStore(tmp_path / "job").append(rows_of(("cmax", "none", "pipes"), trials=failed))
    cell = tables.summarize(tables.load_trials([tmp_path]))[("cmax", "none", "pipes")]
    assert (cell.n, cell.succ, cell.iters, cell.iters_success) == (2, 0.0, 13.5, None)
    body = [line for line in tables.render_markdown({("cmax", "none", "pipes"): cell}).splitlines()
            if line.startswith("| CMAX")]
    assert body == ["| CMAX | 0.00 | 13.50 | – | 2.00 | 20.00 | 0.00 | 22.00 | 2 "
                    "| – | – | – | – | – | – | – | 0 |"]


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
    note = tables.settings_note(tables.load_trials([tmp_path]))
    assert note == [
        ("All rows", [("pop_batch", "64"), ("capacity", "65536"), ("compact_to", "8"),
                      ("contact mark", "estimate (radius 0 m)"), ("first_link", "true"),
                      ("backend", "geometric (timing physical)"),
                      ("contact", "oracle (noise 0.03 m)"), ("CMAX delta", "0.3"),
                      ("CMAX metric", "euclidean"), ("CMAX cost", "inverse")]),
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
        "(noise 0.03 m); CMAX delta: 0.3; CMAX metric: euclidean; CMAX cost: inverse\n"
        "- **CHS, Pipes:** plan budget: wall clock 5 s\n"
        "- **CMAX + CNN, Shelf:** plan budget: 2e5 expansions per plan call (deterministic)\n")
    assert md in capsys.readouterr().out
    tex = out.with_suffix(".tex").read_text(encoding="utf-8")
    assert (r"\par{\footnotesize Settings. \textit{All rows:} pop\_batch: 64; capacity: 65536; "
            r"compact\_to: 8; ") in tex
    assert (r"CMAX cost: inverse \newline \textit{CHS, Pipes:} plan budget: wall clock 5 s "
            r"\newline \textit{CMAX + CNN, Shelf:} plan budget: 2e5 expansions per plan call "
            r"(deterministic)}" + "\n" + r"\end{table*}") in tex


def test_settings_note_old_and_missing_meta(tmp_path):
    """An old-style meta gives what it holds (in its old places) and 'not recorded' for the
    rest; a job without store_meta.json records nothing."""
    job_with_meta(tmp_path / "new", ("chs", "none", "pipes"),
                  meta_with(pop_batch=256, capacity=524288))
    job_with_meta(tmp_path / "old", ("cmax", "cnn", "shelf"), OLD_META)
    assert tables.settings_note(tables.load_trials([tmp_path])) == [
        ("All rows", [("plan budget", "wall clock 5 s"), ("pop_batch", "256"),
                      ("capacity", "524288"), ("CMAX delta", "3"),
                      ("CMAX metric", "not recorded"), ("CMAX cost", "not recorded")]),
        ("CHS, Pipes", [("compact_to", "8"), ("contact mark", "estimate (radius 0 m)"),
                        ("first_link", "true"), ("backend", "geometric (timing physical)"),
                        ("contact", "oracle (noise 0.03 m)")]),
        ("CMAX + CNN, Shelf", [("compact_to", "not recorded"), ("contact mark", "not recorded"),
                               ("first_link", "not recorded"), ("backend", "geometric"),
                               ("contact", "not recorded (noise 0.03 m)")]),
    ]

    bare = job_with_meta(tmp_path / "bare" / "job", ("wunknown", "none", "pipes"), None)
    assert tables.settings_note(tables.load_trials([bare])) == [
        ("All rows", [(title, "not recorded") for title in (
            "plan budget", "pop_batch", "capacity", "compact_to", "contact mark", "first_link",
            "backend", "contact")]),
    ]


def test_settings_note_joins_the_jobs_of_one_row(tmp_path):
    job_with_meta(tmp_path / "a", ("chs", "none", "pipes"), meta_with(pop_batch=64))
    job_with_meta(tmp_path / "a2", ("chs", "none", "pipes"), meta_with(pop_batch=128),
                  seed_offset=100)
    job_with_meta(tmp_path / "b", ("wunknown", "none", "pipes"), meta_with(pop_batch=64))
    note = dict(tables.settings_note(tables.load_trials([tmp_path])))
    assert note["CHS, Pipes"] == [("pop_batch", "128 / 64")]
    assert note["Ŵ (no pred), Pipes"] == [("pop_batch", "64")]


def test_settings_note_refuses_a_broken_meta(tmp_path):
    job = job_with_meta(tmp_path / "a", ("chs", "none", "pipes"), None)
    (job / "store_meta.json").write_text("{not json", encoding="utf-8")
    with pytest.raises(ValueError, match=r"store_meta.json is not valid JSON"):
        tables.settings_note(tables.load_trials([job]))


def _cell(iters, succ, total):
    return tables.Cell(n=10, succ=succ, iters=iters, iters_success=None, plan=0.0, exec=0.0,
                  pred=0.0, total=total)


def test_predictor_effect_against_the_same_planner_without_one():
    cells = {("chs", "none", "pipes"): _cell(10.0, 0.8, 300.0),
             ("chs", "cnn", "pipes"): _cell(4.0, 0.95, 150.0),
             ("cmax", "cnn", "pipes"): _cell(5.0, 0.7, 100.0)}  # no CMAX row to compare with
    effect = tables.effects(cells)
    assert set(effect) == {("chs", "cnn", "pipes")}
    e = effect[("chs", "cnn", "pipes")]
    assert (e.iter_cut, round(e.succ_change, 9), e.total_ratio) == (2.5, 0.15, 2.0)
    md = tables.render_effects(cells, paper=True)
    # the paper's CHS -> CHS + CNN on pipes: 11.15 / 5.76 iterations, 0.83 -> 1.00,
    # 347.14 / 200.22 s
    assert ("| Pipes (Valve Manipulation) | CHS + CNN | 2.50× (1.94×) | +0.15 (+0.17) "
            "| 2.00× (1.73×) |") in md
    assert "CMAX + CNN" not in md
    assert tables.render_effects({("chs", "none", "pipes"): _cell(1.0, 1.0, 1.0)}) == ""
    assert "*Predictor effect.*" in tables.render_markdown(cells, paper=True)


def test_bounds_are_never_rows_of_table_i_and_are_shown_apart():
    """`predictor=truth` rows: not in Table I, its effect table, LaTeX or plot; in the bounds'
    own table with their effect and expansions per plan (hand-set cells)."""
    base = dataclasses_replace(_cell(10.0, 0.8, 300.0), exp_per_plan=4000.0)
    bound = dataclasses_replace(_cell(4.0, 1.0, 120.0), exp_per_plan=2500.0)
    cells = {("chs", "none", "pipes"): base, ("chs", "truth-all", "pipes"): bound,
             ("chs", "cnn", "pipes"): _cell(8.0, 0.8, 250.0)}
    assert tables._rows(cells, paper=False) == [("chs", "none"), ("chs", "cnn")]
    md = tables.render_markdown(cells, paper=True)
    table_i = md.split("*Predictor effect.*")[0]
    assert "bound" not in table_i and "truth" not in tables.render_latex(cells, paper=True)
    effects = md.split("*Predictor effect.*")[1].split("*Bounds.*")[0]
    assert "true occupancy" not in effects and "CHS + CNN" in effects
    assert ("| Pipes (Valve Manipulation) | CHS + true occupancy of every object (bound) | 10 | "
            "1.00 | +0.20 | 4.00 | 2.50× | 2,500 | 4,000 |") in md.split("*Bounds.*")[1]
    assert tables.render_bounds({("chs", "none", "pipes"): base}) == ""


def test_expansions_per_plan_pool_the_trials(sweep):
    cells = tables.summarize(tables.load_trials([sweep]))
    # every trial expanded 1000 nodes: CHS's 4 trials 4000 over 3 + 5 + 20 + 4 = 32 plans
    assert cells[("chs", "none", "pipes")].exp_per_plan == pytest.approx(4000 / 32)
