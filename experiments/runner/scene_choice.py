"""Which candidate scene each index of a job gets, remembered across jobs.

Scene `i` of a job is the first solvable candidate of `scene_seed(seed, i, 0), (seed, i, 1), ...`
(`Job.scenes_for`). That choice depends on the domain, its settings, the seed and the search the
solvability check runs, not on the planner (with nothing learned every planner's edge cost is
c_dist or infinite; tests/experiments/test_scene_choice.py checks it), so every job of a sweep in
one domain makes the same choices. They are looked up here before anything is planned: first in
the shipped choices (`results/scenes/`, made by `python -m experiments.choose_scenes`; a checkout's
alone, the wheel does not carry them), then in the cache the runs write (`$BLINDJAX_SCENE_CACHE`,
default `~/.cache/blindjax/scenes`). On an H100 the 200-scene choice of the `paper` pipes preset
took 173 s (one round: the CPU finds all 200 first candidates solvable, in either domain), more
than a whole CHS job of the v1 scenes (122 s), and every job of a sweep paid it again.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import pathlib
import sys
import tempfile

SHIPPED_DIR = pathlib.Path(__file__).resolve().parents[2] / "results" / "scenes"
FORMAT = 1


def cache_dir() -> pathlib.Path:
    env = os.environ.get("BLINDJAX_SCENE_CACHE")
    return pathlib.Path(env) if env else pathlib.Path.home() / ".cache" / "blindjax" / "scenes"


def choice_key(spec, solvable_steps: int) -> dict:
    """What the choice of a job's scenes depends on (JSON-ready)."""
    search = dataclasses.asdict(spec.loop.search)
    del search["timeout_s"]  # the solvability check has no wall clock
    domain_config = None if spec.domain_config is None else dataclasses.asdict(spec.domain_config)
    return json.loads(json.dumps({
        "format": FORMAT, "domain": spec.domain, "domain_config": domain_config,
        "seed": spec.seed, "search": search, "resolution": spec.loop.resolution,
        "solvable_steps": solvable_steps}, default=str))


class SceneChoices:
    """Chosen seeds by scene index for one `choice_key`: `lookup(indices)`, `record(chosen)`.

    Files are `<domain>-<hash of the key>.json` holding the key and {index: seed}; one whose key
    differs (a hash collision or a hand-edited file) is not read. The cache is written by an
    atomic rename of the merged choices, so concurrent jobs lose at most each other's additions.
    """

    def __init__(self, key: dict, read_dirs: list[pathlib.Path], write_dir: pathlib.Path | None):
        self.key = key
        digest = hashlib.blake2b(json.dumps(key, sort_keys=True).encode(), digest_size=8)
        self.name = f"{key['domain']}-{digest.hexdigest()}.json"
        self.read_dirs, self.write_dir = read_dirs, write_dir

    @classmethod
    def for_spec(cls, spec, solvable_steps: int) -> SceneChoices:
        cache = cache_dir()
        return cls(choice_key(spec, solvable_steps), [SHIPPED_DIR, cache], cache)

    def _read(self, directory: pathlib.Path) -> dict[int, int]:
        path = directory / self.name
        try:
            data = json.loads(path.read_text())
        except FileNotFoundError:
            return {}
        except (OSError, ValueError) as e:
            print(f"scene choices {path} unreadable ({e}): choosing again", file=sys.stderr)
            return {}
        if data.get("key") != self.key:
            return {}
        return {int(i): int(s) for i, s in data["seeds"].items()}

    def lookup(self, indices) -> dict[int, int]:
        known: dict[int, int] = {}
        for d in self.read_dirs:
            known.update(self._read(d))
        return {i: known[i] for i in indices if i in known}

    def record(self, chosen: dict[int, int], directory: pathlib.Path | None = None) -> None:
        directory = self.write_dir if directory is None else directory
        if directory is None or not chosen:
            return
        try:
            directory.mkdir(parents=True, exist_ok=True)
            seeds = self._read(directory)
            seeds.update(chosen)
            body = json.dumps({"key": self.key, "seeds": {str(i): seeds[i] for i in sorted(seeds)}},
                              indent=1)
            fd, tmp = tempfile.mkstemp(dir=directory, prefix=".", suffix=".json")
            with os.fdopen(fd, "w") as f:
                f.write(body)
            os.chmod(tmp, 0o644)  # mkstemp's 0600 would hide a shared cache from its other users
            os.replace(tmp, directory / self.name)
        except OSError as e:  # a read-only home: the job still runs, the next one chooses again
            print(f"scene choices not cached in {directory} ({e})", file=sys.stderr)
