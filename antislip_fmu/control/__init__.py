"""The adaptive anti-slip controller (pure Python, no FMI): observer, filters, RLS, speed estimator.

Public API:
    ControllerParameters, AntiSlipController, ControllerOutputs, OUTPUT_NAMES, make_controller
    DisturbanceObserver, RLS2, RLS3, forgetting_factor, Biquad, Lag, g0_coefficients, g1_coefficients
"""

from .controller import OUTPUT_NAMES, PHASE_NONE, PHASE_NOSLIP, PHASE_SLIP, AntiSlipController, ControllerOutputs, make_controller
from .filters import Biquad, Lag, g0_coefficients, g1_coefficients, lag_coefficients
from .observer import DisturbanceObserver
from .parameters import MODES, SLIP_MODELS, ControllerParameters
from .rls import RLS2, RLS3, forgetting_factor

__all__ = [
    "AntiSlipController", "Biquad", "ControllerOutputs", "ControllerParameters", "DisturbanceObserver", "Lag",
    "MODES", "OUTPUT_NAMES", "PHASE_NONE", "PHASE_NOSLIP", "PHASE_SLIP", "RLS2", "RLS3", "SLIP_MODELS",
    "forgetting_factor", "g0_coefficients", "g1_coefficients", "lag_coefficients", "make_controller",
]
