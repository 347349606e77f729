"""Scene-difficulty calibration against the paper's CHS row (issue 23).

Each candidate setting is a set of domain knobs (`SETTINGS`, tags t1..t3 from easy to hard,
shared by the domains; `DOMAIN_SETTINGS`, one domain's own, e.g. shelf t4);
one CHS job of `experiment=table1` per domain and setting runs into SWEEP/<domain>-chs-<tag>.
This script reads those jobs, scores every setting by its distance to the paper's CHS row,

    score = |success - paper| / 0.10 + |iterations - paper| / (0.25 * paper iterations),

and picks per domain the setting with the lowest score (only complete jobs compete). CMAX and
Ŵ are held out: they are never looked at here.

    python -m experiments.calibrate overrides TAG [--domain D]  # the Hydra overrides of a setting
    python -m experiments.calibrate pick SWEEP [--scenes 100] [--out calibration.json]
        [--chosen DOMAIN]   # print only DOMAIN's chosen overrides (for a shell script)
    python -m experiments.calibrate todo SWEEP calibration|rows [--planners chs,cmax]
        [--extra k=v,...]   # the device driver's sweep specs of the jobs not yet complete
                            # (rows: once calibrated); --extra: overrides for every job

Order of the calibration stages: t2, t3, t1 (the middle first, the easiest last), so that a
deadline costs the setting least likely to be chosen.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from experiments.report import PAPER, load_trials, summarize

DOMAINS = ("pipes", "shelf")
SETTINGS = {
    "t1": {"clearance": 0.02, "direct_probability": 0.1, "max_blockers": 4},
    "t2": {"clearance": 0.01, "direct_probability": 0.0, "max_blockers": 6},
    "t3": {"clearance": 0.0, "direct_probability": 0.0, "max_blockers": 8, "blocker_points": 12},
}
# Settings one domain alone has (its own knobs), run after the shared ones: t3 did not make the
# shelves harder than t2 for CHS (success 0.83 against the paper's 0.52).
DOMAIN_SETTINGS = {
    "shelf": {"t4": {"clearance": 0.0, "direct_probability": 0.0, "max_blockers": 12,
                     "blocker_points": 16, "min_partitions": 2, "min_objects": 9}},
}
ORDER = ("t2", "t3", "t1")
CALIBRATION_SCENES = 100
ROW_SCENES = 200
SUCCESS_TOL = 0.10
ITERS_TOL = 0.25


def settings_of(domain: str) -> dict:
    """The candidate settings of `domain`: the shared ones, then its own."""
    return {**SETTINGS, **DOMAIN_SETTINGS.get(domain, {})}


def order_of(domain: str) -> tuple:
    return ORDER + tuple(DOMAIN_SETTINGS.get(domain, {}))


def overrides(tag: str, domain: str | None = None) -> str:
    """`domain.k=v,...` of a setting (of `domain`, or a shared one), as the device driver's
    sweep stage specs take them."""
    known = settings_of(domain) if domain else SETTINGS
    if tag not in known:
        raise SystemExit(f"unknown setting {tag!r}"
                         f"{f' of {domain}' if domain else ''}: one of {', '.join(known)}")
    return ",".join(f"domain.{k}={v}" for k, v in known[tag].items())


def score(success: float, iters: float, domain: str) -> float:
    ref_s, ref_i = PAPER[("chs", "none")][domain][:2]
    return abs(success - ref_s) / SUCCESS_TOL + abs(iters - ref_i) / (ITERS_TOL * ref_i)


def pick(sweep: Path, scenes: int) -> dict:
    """{domain: {"settings": [...per tag...], "chosen": tag or None}} from the jobs in `sweep`."""
    out = {}
    for domain in DOMAINS:
        rows = []
        for tag, knobs in settings_of(domain).items():
            job = sweep / f"{domain}-chs-{tag}"
            row = {"tag": tag, "knobs": knobs, "job": str(job), "n": 0}
            if job.is_dir():
                try:
                    cell = summarize(load_trials([job]))[("chs", "none", domain)]
                except ValueError:  # no trials yet
                    cell = None
                if cell is not None:
                    row.update(n=cell.n, success=cell.succ, iters=cell.iters,
                               iters_success=cell.iters_success,
                               score=score(cell.succ, cell.iters, domain))
            row["complete"] = row["n"] >= scenes
            rows.append(row)
        done = [r for r in rows if r["complete"]]
        chosen = min(done, key=lambda r: r["score"])["tag"] if done else None
        ref = PAPER[("chs", "none")][domain][:2]
        out[domain] = {"paper_chs": {"success": ref[0], "iters": ref[1]},
                       "settings": rows, "chosen": chosen,
                       "all_complete": len(done) == len(rows)}
    return out


def n_trials(job: Path) -> int:
    if not job.is_dir():
        return 0
    try:
        return load_trials([job]).num_rows
    except ValueError:  # no trials yet
        return 0


def todo(sweep: Path, what: str, planners: list[str], calibration_scenes: int = CALIBRATION_SCENES,
         row_scenes: int = ROW_SCENES, extra: str = "") -> list[str]:
    """Stage specs (DOMAIN/PLANNER@TAG:OVERRIDES) of the incomplete jobs, in run order; `extra`
    (k=v,...) is appended to every job's overrides."""
    tail = f",{extra}" if extra else ""
    if what == "calibration":
        return [f"{d}/chs@{t}:{overrides(t, d)}{tail}" for d in DOMAINS for t in order_of(d)
                if n_trials(sweep / f"{d}-chs-{t}") < calibration_scenes]
    result = pick(sweep, calibration_scenes)
    if not all(r["all_complete"] for r in result.values()):
        return []
    return [f"{d}/{p}@paper:{overrides(result[d]['chosen'], d)}{tail}" for p in planners
            for d in DOMAINS if n_trials(sweep / f"{d}-{p}-paper") < row_scenes]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    o = sub.add_parser("overrides")
    o.add_argument("tag")
    o.add_argument("--domain", choices=DOMAINS, default=None)
    p = sub.add_parser("pick")
    p.add_argument("sweep", type=Path)
    p.add_argument("--scenes", type=int, default=CALIBRATION_SCENES)
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--chosen", choices=DOMAINS, default=None)
    t = sub.add_parser("todo")
    t.add_argument("sweep", type=Path)
    t.add_argument("what", choices=("calibration", "rows"))
    t.add_argument("--planners", default="chs,cmax")
    t.add_argument("--calibration-scenes", type=int, default=CALIBRATION_SCENES)
    t.add_argument("--row-scenes", type=int, default=ROW_SCENES)
    t.add_argument("--extra", default="", help="k=v,... appended to every job's overrides")
    args = ap.parse_args(argv)
    if args.cmd == "todo":
        print(" ".join(todo(args.sweep, args.what, args.planners.split(","),
                            args.calibration_scenes, args.row_scenes, args.extra)))
        return 0
    if args.cmd == "overrides":
        print(overrides(args.tag, args.domain))
        return 0
    result = pick(args.sweep, args.scenes)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=1))
    if args.chosen:
        tag = result[args.chosen]["chosen"]
        if tag is None or not result[args.chosen]["all_complete"]:
            print(f"calibration of {args.chosen} is not complete", file=sys.stderr)
            return 1
        print(overrides(tag, args.chosen))
        return 0
    for domain, r in result.items():
        print(f"{domain}: paper CHS {r['paper_chs']}, chosen {r['chosen']}")
        for s in r["settings"]:
            if s["n"]:
                print(f"  {s['tag']} n={s['n']} success={s['success']:.2f} "
                      f"iters={s['iters']:.2f} score={s['score']:.2f}")
            else:
                print(f"  {s['tag']} no trials")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
