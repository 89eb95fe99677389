"""Table I and the simulation condition of Ratiroch-Anant et al. (2006), declared once.

The plant's parameters start at these values, the controller's known constants and initial
guesses too, and the benchmarks compare estimates with them. SI units throughout.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["TableI", "TABLE_I"]


@dataclass(frozen=True)
class TableI:
    """The paper's Table I (motor, wheel, vehicle, amplifier) and its simulation condition."""

    J: float = 4.00e-5  #: wheel and rotor moment of inertia [kg m^2]
    M: float = 0.06  #: vehicle mass [kg]
    r: float = 0.03  #: wheel radius [m]
    B: float = 2.48e-5  #: viscous friction of the wheel [N m s/rad]
    D: float = 7.84e-3  #: Coulomb friction torque of the wheel [N m]
    L: float = 6.0e-3  #: armature inductance [H]
    R: float = 4.5  #: armature resistance [Ohm]
    Ke: float = 0.07162  #: back-EMF constant [V s/rad]
    Kt: float = 0.07154  #: torque constant [N m/A]
    KiRi: float = 5 * 0.2  #: current feedback gain K_i R_i of the amplifier [V/A]
    K1: float = 4 * 15.0  #: amplifier gain G_i K_p [-]
    Ta: float = 0.01  #: amplifier time constant [s]
    noise_variance: float = 1.0e-6  #: observation noise of the motor speed signal [V^2]
    S_v: float = 3.183e-2  #: speed-to-voltage constant of the speed detector [V s/rad]
    N: float = 0.7  #: vertical force on the wheel (simulation condition) [N]
    C: float = 0.0  #: viscous friction of the vehicle body (ignored in the paper) [N s/m]
    T: float = 1.0e-3  #: control period [s]


#: The values of the paper.
TABLE_I = TableI()
