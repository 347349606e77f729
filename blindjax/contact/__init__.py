"""Contact localization: the estimate the loop reads and the localizers (`oracle`, `cpf`;
registered in `blindjax.stages`). Detection, the momentum observer, is `blindjax.robot.observer`.

    localizer = OracleLocalizer(grid, robot)            # or LOCALIZERS.make("oracle", grid, robot)
    estimate = localizer(execution, known_free, keys)   # ContactEstimate, B leading
"""

from blindjax.contact.cpf import CPFConfig, CPFLocalizer, particle_filter
from blindjax.contact.oracle import OracleConfig, OracleLocalizer
from blindjax.contracts import ContactEstimate, Localizer

__all__ = ["CPFConfig", "CPFLocalizer", "ContactEstimate", "Localizer", "OracleConfig",
           "OracleLocalizer", "particle_filter"]
