"""Occupancy: the partial map and its contact marks, the predictor protocol, the predictors
(`none`, `cnn`, `diffusion`; registered in `blindjax.stages`), the known-region guarantee.

    predictor = CNNPredictor("pipes")              # or PREDICTORS.make("cnn", "pipes")
    estimates = predictor(partial_maps, keys)      # (B, X', Y', Z') in [0, 1]
"""

from blindjax.contracts import Predictor  # the contract
from blindjax.occupancy.learned import (
    CNNConfig,
    CNNPredictor,
    DiffusionPredictor,
    DiffusionPredictorConfig,
)
from blindjax.occupancy.partial_map import (
    CONTACT_MARKS,
    contact_marks,
    estimate_voxels,
    partial_map,
)
from blindjax.occupancy.predictor import (
    NoPredictor,
    NoPredictorConfig,
    check_prediction,
    reimpose_known,
)

__all__ = ["CONTACT_MARKS", "CNNConfig", "CNNPredictor", "DiffusionPredictor", "DiffusionPredictorConfig",
           "NoPredictor", "NoPredictorConfig", "Predictor", "check_prediction", "contact_marks",
           "estimate_voxels", "partial_map", "reimpose_known"]
