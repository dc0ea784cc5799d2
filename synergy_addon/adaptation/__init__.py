"""The two adaptation stages: muscle parameters (eq. 7) and C(t) with the activation filter (eq. 8).

Modules: :mod:`.objectives` (tracking residuals and costs), :mod:`.solver`
(bounded Levenberg-Marquardt on batched rollouts), :mod:`.parameters`
(stage 2; its Levenberg-Marquardt runs from the starts and restarts in
:mod:`.starts`), :mod:`.coefficients` (stage 3), :mod:`.results` (the one
:class:`StageResult`), :mod:`.status` (why an optimiser stopped).
"""

from .coefficients import inverse_activation_filter, optimise_coefficients
from .objectives import Trial
from .parameters import ParameterSpace, identifiable, optimise_parameters
from .results import StageResult
from .status import IterationLog, Outcome, Status

__all__ = [
    "IterationLog",
    "Outcome",
    "ParameterSpace",
    "StageResult",
    "Status",
    "Trial",
    "identifiable",
    "inverse_activation_filter",
    "optimise_coefficients",
    "optimise_parameters",
]
