"""The composition root: every built-in stage registered by name, in one place.

    from blindjax.stages import BACKENDS, LOCALIZERS, PLANNERS, PREDICTORS
    planner = PLANNERS.make("chs", grid, robot)                # or config=CHSConfig(...)
    backend = BACKENDS.make("geometric", grid, robot)
    localizer = LOCALIZERS.make("oracle", grid, robot)
    predictor = PREDICTORS.make("cnn", "pipes")                # (domain, config)

Each entry is a factory with its settings dataclass (`blindjax.registry`); the runner builds
the settings from Hydra's config and the stage from the settings, and `experiments.runner.config`
derives each option's schema from the same dataclass. The stage packages know nothing of this
module: it sits above them all (robot → world → stages' packages → here → loop's callers).
To add a stage, write its module and register it below (`docs/design.md` says how).
"""

from __future__ import annotations

from blindjax.contact import CPFConfig, CPFLocalizer, OracleConfig, OracleLocalizer
from blindjax.contact.posterior import PosteriorConfig, PosteriorLocalizer
from blindjax.hardware import ReplayBackend, ReplayConfig, RTDEBackend, RTDEConfig
from blindjax.occupancy import (
    CNNConfig,
    CNNPredictor,
    DiffusionPredictor,
    DiffusionPredictorConfig,
    NoPredictor,
    NoPredictorConfig,
)
from blindjax.occupancy.truth import TruthConfig, TruthPredictor
from blindjax.planning.chs import CHS, CHSConfig
from blindjax.planning.cmax import CMAX, CMAXConfig
from blindjax.planning.freespace import FreeSpace, FreeSpaceConfig
from blindjax.planning.wunknown import WUnknown, WUnknownConfig
from blindjax.registry import Registry
from blindjax.sim import GeometricBackend, GeometricConfig, MjxBackend, MjxConfig

PLANNERS = Registry("planner")
PLANNERS.register("chs", CHS, CHSConfig,
                  "collision hypothesis sets (the paper's planner): complete, biased by CHS")
PLANNERS.register("cmax", CMAX, CMAXConfig,
                  "CMAX: inflated costs near observed discrepancies (complete)")
PLANNERS.register("wunknown", WUnknown, WUnknownConfig,
                  "Ŵ_unknown: plan on the occupancy estimate, prune above its threshold")
PLANNERS.register("freespace", FreeSpace, FreeSpaceConfig,
                  "free-space assumption: unknown is free, contact marks are occupied")

BACKENDS = Registry("backend")
BACKENDS.register("geometric", GeometricBackend, GeometricConfig,
                  "swept-volume test against the true occupancy (the paper's simulation)")
BACKENDS.register("mjx", MjxBackend, MjxConfig,
                  "MJX physics: torque controller, sensor noise, model error, momentum observer")
BACKENDS.register("rtde", RTDEBackend, RTDEConfig,
                  "a real UR10e (or the emulator) through ur-rtde, one scene")
BACKENDS.register("replay", ReplayBackend, ReplayConfig, "an rtde trial's signal log re-run offline")

LOCALIZERS = Registry("contact localizer")
LOCALIZERS.register("oracle", OracleLocalizer, OracleConfig,
                    "true contact point + N(0, σ²), projected to the surface (paper's simulation)")
LOCALIZERS.register("cpf", CPFLocalizer, CPFConfig,
                    "contact particle filter on the observer's residual (needs joint signals)")
LOCALIZERS.register("posterior", PosteriorLocalizer, PosteriorConfig,
                    "exhaustive posterior over the surface samples, decided for the 4 cm "
                    "criterion (needs joint signals)")

PREDICTORS = Registry("predictor")
PREDICTORS.register("none", NoPredictor, NoPredictorConfig,
                    "the partial map itself (CHS, CMAX, Ŵ without prediction)")
PREDICTORS.register("cnn", CNNPredictor, CNNConfig,
                    "the paper's 3D U-Net with deformable sampling (shipped checkpoint)")
PREDICTORS.register("diffusion", DiffusionPredictor, DiffusionPredictorConfig,
                    "guided DPM-Solver++(2M) with RePaint re-imposition, mean of n_samples")
PREDICTORS.register("truth", TruthPredictor, TruthConfig,
                    "diagnosis only, a bound: the scenes' true occupancy (touched objects or all)")

__all__ = ["BACKENDS", "LOCALIZERS", "PLANNERS", "PREDICTORS"]
