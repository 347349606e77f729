"""Where blindjax's shipped data lives: Hydra's configs (`conf/`, scene files in `conf/scene/`)
and the trained checkpoints (`results/checkpoints/`).

    checkout, editable install   the repository's conf/ and results/checkpoints/
    installed wheel              blindjax/_data/conf/ and blindjax/_data/checkpoints/: the same
                                 files, which pyproject.toml maps into the wheel (not moved)
    BLINDJAX_CONF=DIR            your own conf/ tree instead (its scene/ holds the scenes)
    BLINDJAX_CHECKPOINTS=DIR     your own checkpoints/ tree instead ({cnn,diffusion}/<domain>/,
                                 link_estimator/)

The functions read the variables when called; the modules' path constants
(`blindjax.occupancy.checkpoint.SHIPPED`, `blindjax.contact.link_estimator.SHIPPED`,
`blindjax.hardware.scene.SCENE_DIR`, `experiments.runner.config.CONFIG_DIR`) call them at import.
"""

from __future__ import annotations

import os
from importlib.resources import files
from pathlib import Path

CONF_ENV = "BLINDJAX_CONF"
CHECKPOINTS_ENV = "BLINDJAX_CHECKPOINTS"

SOURCE_ROOT = Path(__file__).resolve().parents[1]
"""The directory holding the blindjax package: the repository in a checkout or editable install
(where the training and benchmark scripts write results/), site-packages in an installed wheel."""


def _shipped(env: str, installed: str, in_repo: str) -> Path:
    """$env if set; else the wheel's blindjax/_data/<installed>; else the repository's
    <in_repo> (a checkout or editable install, whose package has no _data/)."""
    override = os.environ.get(env)
    if override:
        return Path(override).expanduser().resolve()
    copy = files("blindjax") / "_data" / installed
    if copy.is_dir():
        return Path(str(copy))
    return SOURCE_ROOT / in_repo


def conf_dir() -> Path:
    """Hydra's primary config directory (config.yaml and the groups)."""
    return _shipped(CONF_ENV, "conf", "conf")


def scene_dir() -> Path:
    """The scene files, `<name>.yaml` for `scene=<name>` and `load_scene(<name>)`."""
    return conf_dir() / "scene"


def checkpoint_dir() -> Path:
    """The shipped checkpoints: predictors in <kind>/<domain>/, the link estimator in
    link_estimator/."""
    return _shipped(CHECKPOINTS_ENV, "checkpoints", "results/checkpoints")


__all__ = ["CHECKPOINTS_ENV", "CONF_ENV", "SOURCE_ROOT", "checkpoint_dir", "conf_dir", "scene_dir"]
