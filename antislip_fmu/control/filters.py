"""Discrete filters of the controller: the estimation filters G0, G1 (eqs. 20-21) and first-order lags.

Estimation filters, eq. (20)::

    G0(s) = 1 / (1 + T1 s)^2,      G1(s) = s G0(s)

discretised by the bilinear (Tustin) transform of eq. (21), ``s = (2/T) (z - 1)/(z + 1)``. With
``p = (2 T1 - T) / (2 T1 + T)`` and ``g = T^2 / (2 T1 + T)^2``::

    G0(z) = g (1 + 2 z^-1 + z^-2) / (1 - 2 p z^-1 + p^2 z^-2)
    G1(z) = 2 T / (2 T1 + T)^2 (1 - z^-2) / (1 - 2 p z^-1 + p^2 z^-2)

First-order lag ``a / (s + a)`` (``a = 1 / T_c``), also by Tustin::

    y_k = beta y_(k-1) + gamma (x_k + x_(k-1)),  beta = (1 - aT/2)/(1 + aT/2),  gamma = (aT/2)/(1 + aT/2)

Every filter here is a direct-feedthrough difference equation written in transposed direct form II:
:meth:`output` gives ``y_k`` from the current input ``x_k`` without changing the state, :meth:`update`
advances the state with the same input. Pure Python floats: these run at every sample.
"""

from __future__ import annotations

import math


def g0_coefficients(T1: float, T: float) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """Bilinear-transform coefficients of G0 = 1/(1 + T1 s)^2 (eq. 21).

    Args:
        T1: filter time constant [s]; T: sampling period [s].

    Returns:
        ``(b, a)`` with ``b = (b0, b1, b2)`` and ``a = (1, a1, a2)``, coefficients of ``z^0, z^-1, z^-2``
        (the convention of ``scipy.signal.bilinear``); input and output in the same unit.
    """
    p = (2.0 * T1 - T) / (2.0 * T1 + T)
    g = T * T / ((2.0 * T1 + T) ** 2)
    return (g, 2.0 * g, g), (1.0, -2.0 * p, p * p)


def g1_coefficients(T1: float, T: float) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """Bilinear-transform coefficients of G1 = s/(1 + T1 s)^2 (eq. 21).

    Args:
        T1: filter time constant [s]; T: sampling period [s].

    Returns:
        ``(b, a)`` as for :func:`g0_coefficients`; the filter has unit 1/s (rad/s in, rad/s^2 out).
    """
    p = (2.0 * T1 - T) / (2.0 * T1 + T)
    c = 2.0 * T / ((2.0 * T1 + T) ** 2)
    return (c, 0.0, -c), (1.0, -2.0 * p, p * p)


def lag_coefficients(Tc: float, T: float) -> tuple[float, float]:
    """Tustin coefficients ``(beta, gamma)`` of the lag 1/(1 + Tc s) sampled at T.

    Args:
        Tc: time constant [s]; T: sampling period [s].
    """
    h = 0.5 * T / Tc
    return (1.0 - h) / (1.0 + h), h / (1.0 + h)


class Biquad:
    """Second-order IIR filter ``b(z^-1)/a(z^-1)`` with ``a0 = 1`` (transposed direct form II).

    Args:
        b: numerator ``(b0, b1, b2)``; a: denominator ``(1, a1, a2)`` (unit: output unit per input unit).
        x0: input [input unit] for which the filter starts in steady state (default 0).
    """

    __slots__ = ("b0", "b1", "b2", "a1", "a2", "s1", "s2")

    def __init__(self, b, a, x0: float = 0.0):
        if a[0] != 1.0:
            raise ValueError(f"Biquad needs a normalised denominator a0 = 1, got a0 = {a[0]!r}")
        self.b0, self.b1, self.b2 = (float(c) for c in b)
        self.a1, self.a2 = float(a[1]), float(a[2])
        self.reset(x0)

    def reset(self, x0: float = 0.0) -> None:
        """Set the state to the steady state for a constant input ``x0`` [input unit]."""
        den = 1.0 + self.a1 + self.a2
        y0 = x0 * (self.b0 + self.b1 + self.b2) / den if den != 0.0 else 0.0
        # transposed DF-II: s2 = b2 x - a2 y, s1 = b1 x - a1 y + s2 at steady state
        self.s2 = self.b2 * x0 - self.a2 * y0
        self.s1 = self.b1 * x0 - self.a1 * y0 + self.s2

    def output(self, x: float) -> float:
        """Output ``y_k`` [output unit] for the current input ``x_k``; the state is not changed."""
        return self.b0 * x + self.s1

    def update(self, x: float) -> float:
        """Advance the state with the current input ``x_k``; returns ``y_k`` [output unit]."""
        y = self.b0 * x + self.s1
        self.s1 = self.b1 * x - self.a1 * y + self.s2
        self.s2 = self.b2 * x - self.a2 * y
        return y

    def response(self, xs) -> list[float]:
        """Outputs for a sequence of inputs, advancing the state (convenience for tests and scripts)."""
        return [self.update(x) for x in xs]


class Lag:
    """First-order lag 1/(1 + Tc s) discretised by Tustin at T.

    Args:
        Tc: time constant [s]; T: sampling period [s]; y0: initial output [signal unit].
    """

    __slots__ = ("beta", "gamma", "s")

    def __init__(self, Tc: float, T: float, y0: float = 0.0):
        if not (Tc > 0.0 and T > 0.0 and math.isfinite(Tc) and math.isfinite(T)):
            raise ValueError(f"Lag needs Tc > 0 and T > 0, got Tc={Tc!r}, T={T!r}")
        self.beta, self.gamma = lag_coefficients(Tc, T)
        self.reset(y0)

    def reset(self, y0: float = 0.0) -> None:
        """Steady state at output ``y0`` (input ``y0`` held) [signal unit]."""
        # y_k = gamma x_k + s, s = beta y_k + gamma x_k; steady state x = y = y0
        self.s = (self.beta + self.gamma) * y0

    def output(self, x: float) -> float:
        """Output ``y_k`` for the current input ``x_k``; the state is not changed."""
        return self.gamma * x + self.s

    def update(self, x: float) -> float:
        """Advance with input ``x_k``; returns ``y_k``."""
        y = self.gamma * x + self.s
        self.s = self.beta * y + self.gamma * x
        return y

    def advance(self, x: float, y: float) -> None:
        """Advance with input ``x_k`` whose output ``y_k`` was already computed by :meth:`output`."""
        self.s = self.beta * y + self.gamma * x
