"""Which finished jobs `experiment=table1` would run differently now: each job directory's
recorded settings (`store_meta.json`, the resume key it ran under) against the resume key the
preset composes today for the same domain, planner and predictor, the predictor's weights
included (`checkpoint.weights_digest` of the one shipped now).

    python -m experiments.stale_jobs DIR... [--experiment table1] [--specs]

Prints one line per job, `current` or `stale` with every setting that changed (recorded ->
now; settings the job does not use, `config.unused_settings` such as β for CHS or CMAX
without a predictor, are left out), and exits 1 if any job is stale or holds no settings.
`--specs` prints only the stale jobs as the device driver's sweep specs
(`DOMAIN/PLANNER[@PREDICTOR:predictor=PREDICTOR]`), to run them again. A job run on purpose with other settings (a β sweep, a bound) is stale by
this measure: the tool compares with the preset, not with the job's own command line.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from hydra import compose, initialize_config_dir

from experiments.report.settings import read_meta
from experiments.runner.config import CONFIG_DIR, resume_key, to_spec, unused_settings
from experiments.runner.store import setting_changes


def current_key(domain: str, planner: str, predictor: str, experiment: str) -> dict:
    """The resume key `experiment=EXPERIMENT` gives the job today (its JSON view)."""
    overrides = [f"experiment={experiment}", f"domain={domain}", f"planner={planner}",
                 f"predictor={predictor}"]
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base=None):
        cfg = compose("config", overrides=overrides)
    return json.loads(json.dumps(resume_key(to_spec(cfg, output_dir=".")), sort_keys=True))


def check(job: Path, experiment: str) -> list[str] | None:
    """The settings that changed since `job` ran and that it uses ([] when none); None when it
    records none."""
    meta = read_meta(job)
    if meta is None:
        return None
    names = (meta.get("domain"), meta.get("planner", {}).get("name"),
             meta.get("predictor", {}).get("name"))
    if not all(isinstance(n, str) for n in names):
        return [f"store_meta.json of an older layout (domain {names[0]!r}): run the job again"]
    return setting_changes(meta, current_key(*names, experiment),
                           unused_settings(names[1], names[2]))


def spec_of(job: Path) -> str:
    meta = read_meta(job)
    d, p, pred = meta["domain"], meta["planner"]["name"], meta["predictor"]["name"]
    return f"{d}/{p}" if pred == "none" else f"{d}/{p}@{pred}:predictor={pred}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m experiments.stale_jobs", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("jobs", nargs="+", type=Path, metavar="DIR", help="job directories")
    ap.add_argument("--experiment", default="table1", help="the preset to compare with")
    ap.add_argument("--specs", action="store_true",
                    help="print only the stale jobs, as the device driver's sweep specs")
    args = ap.parse_args(argv)
    missing = [str(j) for j in args.jobs if not j.is_dir()]
    if missing:
        raise SystemExit(f"error: not a job directory: {', '.join(missing)}")
    stale = 0
    for job in args.jobs:
        changed = check(job, args.experiment)
        if changed is None:
            stale += 1
            if not args.specs:
                print(f"{job}: no store_meta.json (settings not recorded)")
            continue
        stale += bool(changed)
        if args.specs:
            if changed:
                print(spec_of(job))
        else:
            print(f"{job}: " + ("current" if not changed else "stale: " + "; ".join(changed)))
    return 1 if stale else 0


if __name__ == "__main__":
    sys.exit(main())
