"""Contact localization: the estimate the loop reads and the registered localizers.

    localizer = contact.make_localizer("oracle", grid, robot)
    estimate = localizer(execution, known_free, keys)         # ContactEstimate, B leading
"""

from blindjax.contact.cpf import CPFConfig, CPFLocalizer, particle_filter
from blindjax.contact.estimate import ContactEstimate, Localizer
from blindjax.contact.observer import (
    ArmDynamics,
    ObserverConfig,
    ObserverState,
    arm_dynamics,
    observer_init,
    observer_step,
    run_observer,
)
from blindjax.contact.oracle import OracleConfig, OracleLocalizer
from blindjax.registry import Registry

LOCALIZERS = Registry("contact localizer")
LOCALIZERS.register("oracle", OracleLocalizer, OracleConfig,
                    "true contact point + N(0, σ²), projected to the surface (paper's simulation)")
LOCALIZERS.register("cpf", CPFLocalizer, CPFConfig,
                    "contact particle filter on the observer's residual (needs joint signals)")


def make_localizer(name: str, grid, robot, config=None) -> Localizer:
    """The registered localizer `name` (config: its settings dataclass; None = defaults)."""
    entry = LOCALIZERS.get(name)
    return entry.factory(grid, robot, entry.config() if config is None else config)


__all__ = ["CPFConfig", "CPFLocalizer", "ContactEstimate", "LOCALIZERS", "Localizer", "OracleConfig",
           "OracleLocalizer",
           "make_localizer", "particle_filter",
           "ArmDynamics", "ObserverConfig", "ObserverState", "arm_dynamics", "observer_init",
           "observer_step", "run_observer"]
