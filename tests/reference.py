"""Independent reference integrations of the plant equations with scipy.

The equations (the paper's eqs. (1)-(3), (10) and (26): amplifier, armature, wheel with Coulomb
friction, vehicle body, Magic Formula) are written here from the paper, not from the package's code, so that the tests check the equations as well
as the integrator. Used by the plant accuracy tests.
"""

from __future__ import annotations


import numpy as np
from scipy.integrate import solve_ivp

TABLE_I = dict(J=4.00e-5, M=0.06, r=0.03, B=2.48e-5, D=7.84e-3, L=6.0e-3, R=4.5, Ke=0.07162, Kt=0.07154,
               KiRi=1.0, K1=60.0, Ta=0.01, N=0.7, C=0.0)
PAPER_SNOW = (26.66, 1.4, 0.24, 0.4)


def magic_formula(slip, B, C, D, E):
    """Standard Pacejka Magic Formula mu(slip) [-]."""
    return D * np.sin(C * np.arctan(B * slip - E * (B * slip - np.arctan(B * slip))))


def open_loop_reference(u, stop_time, times, p=TABLE_I, tyre=PAPER_SNOW, v_eps=0.01, rtol=1e-11):
    """Reference open-loop run from rest with a constant command ``u`` [V].

    The wheel sticks until the applied torque K_t i - F r reaches D (located by an event), then
    turns forward; returns a dict of arrays at ``times`` [s]: e_i, i, w, v, slip, x.
    """
    P = dict(p)

    def force(w, v):
        vw = P["r"] * w
        slip = (vw - v) / max(abs(vw), abs(v), v_eps)
        return P["N"] * magic_formula(slip, *tyre)

    def rhs(t, y, stuck):
        e_i, i, w, v, x = y
        F = force(w, v)
        de = (P["K1"] * (u - P["KiRi"] * i) - e_i) / P["Ta"]
        di = (e_i - P["R"] * i - P["Ke"] * w) / P["L"]
        dw = 0.0 if stuck else (P["Kt"] * i - P["B"] * w - F * P["r"] - P["D"]) / P["J"]
        dv = (F - P["C"] * v) / P["M"]
        return [de, di, dw, dv, v]

    def breakaway(t, y, stuck):
        return P["Kt"] * y[1] - force(y[2], y[3]) * P["r"] - P["D"]
    breakaway.terminal = True
    breakaway.direction = 1

    opts = dict(method="DOP853", rtol=rtol, atol=1e-14, dense_output=True)
    stuck_phase = solve_ivp(rhs, (0.0, stop_time), [0, 0, 0, 0, 0], args=(True,), events=breakaway, **opts)
    t_break = stuck_phase.t_events[0][0]
    moving = solve_ivp(rhs, (t_break, stop_time), stuck_phase.y[:, -1], args=(False,), **opts)
    times = np.asarray(times)
    y = np.where(times <= t_break, stuck_phase.sol(np.minimum(times, t_break)), moving.sol(np.maximum(times, t_break)))
    e_i, i, w, v, x = y
    vw = P["r"] * w
    slip = (vw - v) / np.maximum(np.maximum(np.abs(vw), np.abs(v)), v_eps)
    return dict(e_i=e_i, i=i, w=w, v=v, slip=slip, x=x, t_break=t_break)
