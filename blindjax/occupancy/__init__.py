"""Occupancy prediction: the predictor protocol, the registry, the known-region guarantee.

    predictor = occupancy.make_predictor("none", "pipes")
    estimates = predictor(partial_maps, keys)      # (B, X', Y', Z') in [0, 1]
"""

from blindjax.occupancy.learned import (
    CNNConfig,
    CNNPredictor,
    DiffusionPredictor,
    DiffusionPredictorConfig,
)
from blindjax.occupancy.predictor import (
    NoPredictor,
    NoPredictorConfig,
    Predictor,
    check_prediction,
    reimpose_known,
)
from blindjax.registry import Registry

PREDICTORS = Registry("predictor")
PREDICTORS.register("none", NoPredictor, NoPredictorConfig,
                    "the partial map itself (CHS, CMAX, Ŵ without prediction)")
PREDICTORS.register("cnn", CNNPredictor, CNNConfig,
                    "the paper's 3D U-Net with deformable sampling (shipped checkpoint)")
PREDICTORS.register("diffusion", DiffusionPredictor, DiffusionPredictorConfig,
                    "guided DPM-Solver++(2M) with RePaint re-imposition, mean of n_samples")


def make_predictor(name: str, domain: str, config=None) -> Predictor:
    """The registered predictor `name` for scenes of `domain` (config: its settings
    dataclass; None = the defaults, e.g. the domain's shipped checkpoint)."""
    entry = PREDICTORS.get(name)
    return entry.factory(domain, entry.config() if config is None else config)


__all__ = ["CNNConfig", "CNNPredictor", "DiffusionPredictor", "DiffusionPredictorConfig",
           "NoPredictor", "NoPredictorConfig", "PREDICTORS", "Predictor", "check_prediction",
           "make_predictor", "reimpose_known"]
