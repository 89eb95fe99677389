"""Unit tests of the controller's blocks against analytic results: G0/G1 (eq. 21), lags, the
disturbance observer (eq. 7), RLS (eqs. 22-25) and the forgetting factor's closed form."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
from scipy import signal

from antislip_fmu.control import (RLS2, RLS3, Biquad, DisturbanceObserver, Lag, forgetting_factor,
                                  g0_coefficients, g1_coefficients)

T = 1e-3
J, B, Kt = 4.00e-5, 2.48e-5, 0.07154


# -- G0, G1 ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("T1", [1e-3, 5e-3, 1e-2, 3.7e-2, 0.2])
def test_g0_g1_coefficients_match_scipy_bilinear(T1):
    """Eq. (21) as printed equals scipy's bilinear transform of 1/(1+T1 s)^2 and s/(1+T1 s)^2."""
    den = [T1 * T1, 2.0 * T1, 1.0]
    for ours, num in ((g0_coefficients(T1, T), [1.0]), (g1_coefficients(T1, T), [1.0, 0.0])):
        b_ref, a_ref = signal.bilinear(num, den, fs=1.0 / T)
        b_ref, a_ref = b_ref / a_ref[0], a_ref / a_ref[0]
        b_ref = np.pad(b_ref, (3 - len(b_ref), 0)) if len(b_ref) < 3 else b_ref
        np.testing.assert_allclose(ours[0], b_ref, rtol=1e-12, atol=1e-15 * max(abs(b_ref)))
        np.testing.assert_allclose(ours[1], a_ref, rtol=1e-12, atol=1e-15)


def test_g0_dc_gain_and_g1_ramp_slope():
    """G0 passes a constant unchanged; G1 of a ramp of slope 7 rad/s^2 tends to 7 (a derivative)."""
    T1 = 1e-2
    g0 = Biquad(*g0_coefficients(T1, T))
    assert g0.response([3.0] * 400)[-1] == pytest.approx(3.0, rel=1e-9)
    g1 = Biquad(*g1_coefficients(T1, T))
    out = g1.response([7.0 * k * T for k in range(600)])
    assert out[-1] == pytest.approx(7.0, rel=1e-9)


def test_biquad_output_does_not_change_state_and_reset_is_steady():
    f = Biquad(*g0_coefficients(1e-2, T), x0=2.5)
    assert f.output(2.5) == pytest.approx(2.5, rel=1e-12)  # steady state at the reset input
    s = (f.s1, f.s2)
    f.output(100.0)
    assert (f.s1, f.s2) == s
    y = f.output(1.0)
    assert f.update(1.0) == y


def test_lag_step_response_is_first_order_with_its_time_constant():
    """Tustin lag 1/(1+Tc s): step response 1 - e^{-t/Tc} to O((T/Tc)^2) after the first samples."""
    Tc = 1e-2
    lag = Lag(Tc, T)
    y = np.array([lag.update(1.0) for _ in range(100)])
    t = np.arange(100) * T
    # Tustin's trapezoid sees the step as half on at t = 0, and y_k = 1 - beta^k / (1 + h) with
    # h = T/(2 Tc) equals 1 - e^{-(t + T/2)/Tc} e^{h^2/2 + O(h^3)}: an error below 0.6 h^2
    h = T / (2 * Tc)
    np.testing.assert_allclose(y, 1.0 - np.exp(-(t + 0.5 * T) / Tc), atol=0.6 * h * h)
    assert y[10] == pytest.approx(1.0 - math.exp(-1.0), abs=0.03)


# -- disturbance observer ---------------------------------------------------------------------------
def _wheel_signals(n, tau_step, w_of_t, dw_of_t, step_at=0):
    """Exact samples of i and w for J w' + B w = Kt i - tau_f with tau_f = tau_step from sample step_at."""
    rows = []
    for k in range(n):
        t = k * T
        tau_f = tau_step if k >= step_at else 0.0
        rows.append(((J * dw_of_t(t) + B * w_of_t(t) + tau_f) / Kt, w_of_t(t), tau_f))
    return rows


@pytest.mark.parametrize("T2", [5e-3, 1e-2, 2e-2])
def test_observer_reaches_a_constant_disturbance_with_time_constant_T2(T2):
    """With J_hat = J, tau_f_hat = Q tau_f: a disturbance step of 5e-3 N m is reached as 1 - e^{-t/T2}
    while the wheel accelerates and decelerates (the inertial and viscous terms cancel exactly)."""
    tau = 5e-3
    w = lambda t: 20.0 + 8.0 * math.sin(2 * math.pi * 3.0 * t)
    dw = lambda t: 8.0 * 2 * math.pi * 3.0 * math.cos(2 * math.pi * 3.0 * t)
    step_at, n = 300, 700  # 300 samples >= 15 T2 for the start-up transient of the observer to die out
    rows = _wheel_signals(n, tau, w, dw, step_at)
    obs = DisturbanceObserver(T2, T, Kt, B)
    obs.reset(rows[0][0], rows[0][1])
    out = []
    for i, wk, _ in rows:
        out.append(obs.output(i, wk, J))
        obs.update(i, wk)
    out = np.array(out)
    t = (np.arange(n) - step_at) * T
    before = out[step_at - 100:step_at]
    assert np.max(np.abs(before)) < 2e-3 * tau  # no disturbance, nothing observed (the sine is cancelled)
    after = t >= T
    expected = tau * (1.0 - np.exp(-(t[after] + 0.5 * T) / T2))
    np.testing.assert_allclose(out[after], expected, atol=5e-3 * tau)
    # the time constant itself: 63.2 % of the step is crossed at T2 (less the half sample of the
    # trapezoidal rule), found by linear interpolation between samples
    frac = out[step_at:] / tau
    k = int(np.argmax(frac >= 1.0 - math.exp(-1.0)))
    t63 = (k - 1 + (1.0 - math.exp(-1.0) - frac[k - 1]) / (frac[k] - frac[k - 1])) * T
    assert t63 == pytest.approx(T2 - 0.5 * T, abs=0.1 * T)


def test_observer_with_wrong_inertia_sees_the_inertial_torque_error():
    """With J_hat != J and no disturbance, tau_f_hat = (J - J_hat) Q s w: for a ramp of 100 rad/s^2
    it settles at (J - J_hat) 100 N m (Tustin: exact for ramps)."""
    J_hat = 0.5 * J
    obs = DisturbanceObserver(1e-2, T, Kt, B)
    alpha = 100.0
    for k in range(300):
        w = alpha * k * T
        i = (J * alpha + B * w) / Kt
        y = obs.output(i, w, J_hat)
        obs.update(i, w)
    assert y == pytest.approx((J - J_hat) * alpha, rel=1e-6)


def test_observer_tustin_is_ramp_exact_and_zoh_is_biased_by_aT_over_2():
    """Filtered acceleration a (w - Q w) of a ramp: Tustin gives the slope, ZOH aT/(1-e^{-aT}) times it."""
    alpha, T2 = 50.0, 1e-2
    results = {}
    for disc in ("tustin", "zoh"):
        obs = DisturbanceObserver(T2, T, Kt, 0.0, discretisation=disc)
        for k in range(500):
            w = alpha * k * T
            q1, q2 = obs.filtered(0.0, w)
            obs.update(0.0, w)
        results[disc] = obs.a * (w - q2)
    aT = T / T2
    assert results["tustin"] == pytest.approx(alpha, rel=1e-9)
    assert results["zoh"] == pytest.approx(alpha * aT / (1.0 - math.exp(-aT)), rel=1e-6)
    assert results["zoh"] / alpha - 1.0 > 0.05  # 5.1 % too large: why ZOH is not used


def test_observer_equals_the_literal_eq7_for_constant_J_and_does_not_jump_when_J_changes():
    """Split realisation == eq. (7) with state z (both by Tustin) for constant J_hat; when J_hat
    changes by dJ the literal form jumps by -a dJ w, the split one only by -dJ (Q s w)."""
    T2 = 1e-2
    a = 1.0 / T2
    beta = (1 - a * T / 2) / (1 + a * T / 2)
    gamma = (a * T / 2) / (1 + a * T / 2)
    rnd = random.Random(3)
    obs = DisturbanceObserver(T2, T, Kt, B)
    z_state = 0.0  # literal eq. (7): z_k = gamma u_k + s, s <- beta z_k + gamma u_k, u = Kt i + (a J - B) w
    for k in range(300):
        i = 0.2 + 0.05 * math.sin(k * 0.05) + rnd.gauss(0, 0.001)
        w = 30.0 * (1 - math.exp(-k * T / 0.1)) + rnd.gauss(0, 0.03)
        u_lit = Kt * i + (a * J - B) * w
        z = gamma * u_lit + z_state
        literal = z - a * J * w
        split = obs.output(i, w, J)
        assert split == pytest.approx(literal, abs=1e-12)
        z_state = beta * z + gamma * u_lit
        obs.update(i, w)
    dJ = 0.01 * J
    q1, q2 = obs.filtered(i, w)
    jump_split = obs.output(i, w, J + dJ) - obs.output(i, w, J)
    assert jump_split == pytest.approx(-dJ * a * (w - q2), rel=1e-9)
    jump_literal = -a * dJ * w  # z unchanged, output term -a J_hat w
    assert abs(jump_literal) > 20 * abs(jump_split)


# -- RLS -----------------------------------------------------------------------------------------
@pytest.mark.parametrize("k", [0, 1, 10, 100, 1000, 5000])
@pytest.mark.parametrize("lambda0,mu", [(0.95, 0.01), (0.5, 0.001), (1.0, 0.01), (0.99, 0.1)])
def test_forgetting_factor_recursion_equals_closed_form(k, lambda0, mu):
    """lambda_f(k) = 1 - (1 - lambda_f0)(1 - mu)^k after k RLS updates (eq. 25)."""
    rls = RLS2((0.0, 0.0), (1.0, 1.0), lambda0, mu)
    for _ in range(k):
        rls.update(1.0, 0.5, 0.0)
    assert rls.lam == pytest.approx(forgetting_factor(k, lambda0, mu), abs=1e-13)
    assert rls.lam == pytest.approx(1.0 - (1.0 - lambda0) * (1.0 - mu) ** k, abs=1e-13)


def test_rls2_converges_on_a_synthetic_regression():
    rnd = random.Random(11)
    theta = (2.0e-5, -3.0)
    rls = RLS2((0.0, 0.0), (1e-6, 1e2), 0.95, 0.01)
    for _ in range(3000):
        f1, f2 = rnd.gauss(0, 100.0), rnd.gauss(1.0, 0.3)
        rls.update(f1, f2, theta[0] * f1 + theta[1] * f2 + rnd.gauss(0, 1e-4))
    # standard errors: 0.09 % and 0.01 %; tolerances of about 5 of them
    assert rls.theta[0] == pytest.approx(theta[0], rel=5e-3)
    assert rls.theta[1] == pytest.approx(theta[1], rel=1e-3)


def test_rls3_converges_on_a_synthetic_regression_and_matches_batch_least_squares():
    """Noise-free: the exact parameters; with noise and lambda -> 1: batch least squares."""
    rnd = np.random.default_rng(5)
    theta = np.array([9.4e-5, 2.5e-5, 7.8e-3])
    phi = np.column_stack([rnd.normal(0, 80, 4000), rnd.uniform(10, 100, 4000), np.ones(4000)])
    y = phi @ theta + rnd.normal(0, 2e-4, 4000)
    rls = RLS3((0.0, 0.0, 0.0), (1e-2, 1e-2, 1e2), 1.0, 0.0)
    for row, yk in zip(phi, y):
        rls.update(*row, yk)
    batch = np.linalg.lstsq(phi, y, rcond=None)[0]
    np.testing.assert_allclose(rls.theta, batch, rtol=1e-3)
    np.testing.assert_allclose(rls.theta, theta, rtol=0.02)


def test_rls_projection_keeps_the_estimate_in_its_box_and_P_cap_holds():
    rls = RLS2((1.0, 0.0), (10.0, 10.0), 0.9, 0.0, lo=(0.5, -1.0), hi=(2.0, 1.0), P_cap=(10.0, 10.0))
    rnd = random.Random(2)
    for _ in range(500):
        f1 = rnd.gauss(0, 1)
        rls.update(f1, 0.0, 5.0 * f1)  # true theta1 = 5 is outside the box; f2 unexcited
        assert 0.5 <= rls.t1 <= 2.0 and -1.0 <= rls.t2 <= 1.0
        assert rls.p11 <= 10.0 + 1e-12 and rls.p22 <= 10.0 + 1e-12
    assert rls.t1 == 2.0  # pushed to its bound, not beyond


def test_rls_random_walk_tracks_a_drifting_offset():
    """With q on the offset, theta2 follows a slow ramp; without, it lags far behind."""
    rnd = random.Random(4)
    errors = {}
    for q in (0.0, 1e-3):
        rls = RLS2((1.0, 0.0), (1.0, 1.0), 1.0, 0.0, q=(0.0, q))
        for k in range(4000):
            f1 = rnd.gauss(0, 1)
            c = 1e-3 * k
            rls.update(f1, 1.0, 2.0 * f1 + c + rnd.gauss(0, 0.01))
        errors[q] = abs(rls.t2 - c)
    assert errors[1e-3] < 0.05 < errors[0.0]
