"""Recursive least squares with the paper's variable forgetting factor, eqs. (22)-(25).

For a regression ``y(t) = phi(t)' theta + e(t)``::

    eps(t)    = y(t) - phi(t)' theta(t-1)                                    (24)
    lambda(t) = (1 - mu) lambda(t-1) + mu                                    (25)
    k(t)      = P(t-1) phi(t) / (lambda(t) + phi(t)' P(t-1) phi(t))
    theta(t)  = theta(t-1) + k(t) eps(t)                                     (22)
    P(t)      = (P(t-1) - k(t) phi(t)' P(t-1)) / lambda(t)                   (23)

so that ``lambda(k) = 1 - (1 - lambda_0)(1 - mu)^k`` after k updates (:func:`forgetting_factor`):
the estimator forgets quickly at first and stops forgetting after a few ``1/mu`` samples.

Additions, each documented in docs/estimation.md, all off unless asked for:

* projection of ``theta`` onto a box ``[lo, hi]`` after every update (physical ranges), so that no
  estimate can leave the range in which the loop is known to be stable;
* a cap on each diagonal element of P (the whole matrix is scaled down when one exceeds its cap),
  which prevents covariance wind-up when the data stop exciting a direction;
* a random-walk term ``q_j`` added to ``P_jj`` per sample (a Kalman-filter time update), used for a
  parameter that is known to drift, such as the friction torque of the slip-model variant.

The 2- and 3-parameter versions are unrolled by hand (pure Python floats, no numpy) because they run
at every 1 ms sample. P is symmetric; only its upper triangle is stored.
"""

from __future__ import annotations

import math


def forgetting_factor(k: int, lambda0: float, mu: float) -> float:
    """Closed form of eq. (25): forgetting factor [-] after ``k`` updates from ``lambda0`` with rate ``mu``."""
    return 1.0 - (1.0 - lambda0) * (1.0 - mu) ** k


def _check(lambda0: float, mu: float) -> None:
    if not (0.0 < lambda0 <= 1.0):
        raise ValueError(f"RLS forgetting factor lambda0 = {lambda0!r} must lie in (0, 1]")
    if not (0.0 <= mu <= 1.0):
        raise ValueError(f"RLS forgetting rate mu = {mu!r} must lie in [0, 1]")


class RLS3:
    """Three-parameter RLS with variable forgetting, projection and covariance cap.

    Args:
        theta0: initial estimate ``(theta1, theta2, theta3)`` [parameter units].
        P0: initial covariance diagonal ``(P11, P22, P33)`` [parameter unit^2 / output unit^2].
        lambda0: initial forgetting factor in (0, 1] [-].
        mu: forgetting rate of eq. (25) [-].
        lo, hi: projection box for theta (``None``: no bound) [parameter units].
        P_cap: cap of the diagonal of P (``None``: no cap).
        q: random-walk variance added to the diagonal per update ``(q1, q2, q3)``.
    """

    n = 3

    def __init__(self, theta0, P0, lambda0: float = 1.0, mu: float = 0.0,
                 lo=None, hi=None, P_cap=None, q=(0.0, 0.0, 0.0)):
        _check(lambda0, mu)
        self._init = (tuple(float(x) for x in theta0), tuple(float(x) for x in P0), float(lambda0))
        self.mu = float(mu)
        inf = math.inf
        self.lo = tuple(lo) if lo is not None else (-inf, -inf, -inf)
        self.hi = tuple(hi) if hi is not None else (inf, inf, inf)
        self.P_cap = tuple(P_cap) if P_cap is not None else (inf, inf, inf)
        self.q = tuple(float(x) for x in q)
        self.reset()

    def reset(self) -> None:
        """Back to the initial estimate, covariance and forgetting factor."""
        (self.t1, self.t2, self.t3), (self.p11, self.p22, self.p33), self.lam = self._init
        self.p12 = self.p13 = self.p23 = 0.0
        self.k = 0

    @property
    def theta(self) -> tuple[float, float, float]:
        """Current estimate [parameter units]."""
        return (self.t1, self.t2, self.t3)



    def update(self, f1: float, f2: float, f3: float, y: float) -> float:
        """One RLS step with regressor ``(f1, f2, f3)`` and measurement ``y``; returns the a-priori error."""
        mu = self.mu
        lam = (1.0 - mu) * self.lam + mu
        self.lam = lam
        p11, p12, p13, p22, p23, p33 = self.p11, self.p12, self.p13, self.p22, self.p23, self.p33
        g1 = p11 * f1 + p12 * f2 + p13 * f3
        g2 = p12 * f1 + p22 * f2 + p23 * f3
        g3 = p13 * f1 + p23 * f2 + p33 * f3
        den = lam + f1 * g1 + f2 * g2 + f3 * g3
        eps = y - (f1 * self.t1 + f2 * self.t2 + f3 * self.t3)
        k1 = g1 / den
        k2 = g2 / den
        k3 = g3 / den
        t1 = self.t1 + k1 * eps
        t2 = self.t2 + k2 * eps
        t3 = self.t3 + k3 * eps
        lo, hi = self.lo, self.hi
        self.t1 = lo[0] if t1 < lo[0] else hi[0] if t1 > hi[0] else t1
        self.t2 = lo[1] if t2 < lo[1] else hi[1] if t2 > hi[1] else t2
        self.t3 = lo[2] if t3 < lo[2] else hi[2] if t3 > hi[2] else t3
        inv = 1.0 / lam
        q = self.q
        p11 = (p11 - k1 * g1) * inv + q[0]
        p12 = (p12 - k1 * g2) * inv
        p13 = (p13 - k1 * g3) * inv
        p22 = (p22 - k2 * g2) * inv + q[1]
        p23 = (p23 - k2 * g3) * inv
        p33 = (p33 - k3 * g3) * inv + q[2]
        cap = self.P_cap
        scale = 1.0
        if p11 > cap[0]:
            scale = cap[0] / p11
        if p22 > cap[1]:
            scale = min(scale, cap[1] / p22)
        if p33 > cap[2]:
            scale = min(scale, cap[2] / p33)
        if scale < 1.0:
            p11 *= scale
            p12 *= scale
            p13 *= scale
            p22 *= scale
            p23 *= scale
            p33 *= scale
        self.p11, self.p12, self.p13, self.p22, self.p23, self.p33 = p11, p12, p13, p22, p23, p33
        self.k += 1
        return eps


class RLS2(RLS3):
    """Two-parameter RLS with variable forgetting, projection and covariance cap.

    It is :class:`RLS3` with an inert third parameter (regressor 0, covariance 0, no bound, no cap):
    every added term is an exact zero, so the results are those of a two-parameter RLS, bit for bit.
    The arguments are those of :class:`RLS3` with two entries each.
    """

    n = 2

    def __init__(self, theta0, P0, lambda0: float = 1.0, mu: float = 0.0,
                 lo=None, hi=None, P_cap=None, q=(0.0, 0.0)):
        inf = math.inf
        super().__init__((*theta0, 0.0), (*P0, 0.0), lambda0, mu,
                         (*(lo if lo is not None else (-inf, -inf)), -inf),
                         (*(hi if hi is not None else (inf, inf)), inf),
                         (*(P_cap if P_cap is not None else (inf, inf)), inf), (*q, 0.0))

    @property
    def theta(self) -> tuple[float, float]:
        """Current estimate [parameter units]."""
        return (self.t1, self.t2)

    def update(self, f1: float, f2: float, y: float) -> float:
        """One RLS step with regressor ``(f1, f2)`` and measurement ``y``; returns the a-priori error [output unit]."""
        return RLS3.update(self, f1, f2, 0.0, y)
