"""Estimation on the plant (in-process closed loop) with the paper's observation noise.

Numbers quoted in docs/estimation.md come from ``python bench/estimation_report.py``; the tolerances
here are the claims (3 %), with the measured values in the comments.
"""

from __future__ import annotations

import pytest

from antislip_fmu.control import AntiSlipController, ControllerParameters
from antislip_fmu.running.inprocess import pulse_train, run_closed_loop
from antislip_fmu.physics.plant import Plant, PlantParameters

J, R = 4.00e-5, 0.03  # Table I
PAPER_PULSES = pulse_train(0.3, 2.0, 1.0)  # the paper's 0.3 V pulse, repeated: 1 s on, 1 s off
SPIN_TEST = pulse_train(0.6, 2.0, 1.0)  # wheel-spin manoeuvre on snow: 0.6 V for 1 s, then coast


def _rel(estimate, true):
    return estimate / true - 1.0


# -- no-slip model: J + M r^2, M_hat ---------------------------------------------------------------
@pytest.mark.parametrize("M", [0.06, 0.09])
@pytest.mark.slow
def test_noslip_identification_on_dry_asphalt(M):
    """Adaptive mode, nominal guesses (J0 = J, M0 = 0.06 kg), paper's pulses on dry asphalt, 10 s:
    J + M r^2 and M_hat within 3 % (measured: -0.27 %/-0.48 % at 0.06 kg, -0.50 %/-0.74 % at 0.09 kg)."""
    res = run_closed_loop(PlantParameters(M=M, surface="dry_asphalt", noise_enabled=True, noise_seed=1),
                          ControllerParameters(mode="adaptive"), PAPER_PULSES, 10.0)
    assert abs(_rel(res["controller.theta1_noslip"][-1], J + M * R * R)) < 0.03
    assert abs(_rel(res["controller.M_hat"][-1], M)) < 0.03
    assert abs(res["plant.slip"]).max() < 0.05  # it was indeed a no-slip manoeuvre
    assert (res["controller.phase"] == 2).sum() == 0  # and the slip model was never fed


# -- slip model: J_hat from wrong initial guesses ---------------------------------------------------------
def _spin_test(J0_factor, slip_model, M=0.06, seed=1):
    """Open-loop spin test on the paper's snow, 10 s, theta1 = J + M r^2 already identified (so
    noslip_samples = 0 and M0 = (theta1 - J0)/r^2, what the paper's formula gives for the guess J0)."""
    J0 = J0_factor * J
    params = ControllerParameters(mode="open_loop", slip_model=slip_model, J0=J0, M0=M + (J - J0) / R ** 2,
                                  noslip_samples=0)
    return run_closed_loop(PlantParameters(M=M, surface="paper_snow", noise_enabled=True, noise_seed=seed),
                           params, SPIN_TEST, 10.0)


@pytest.mark.parametrize("J0_factor", [0.5, 1.5])
@pytest.mark.slow
def test_friction_offset_variant_converges_to_J_within_3_percent(J0_factor):
    """The default slip model: J_hat within 3 % of J after 10 s (measured -0.23 % from both sides), and
    M_hat = (theta1 - J_hat)/r^2 with it (measured +0.18 %)."""
    res = _spin_test(J0_factor, "friction_offset")
    assert abs(_rel(res["controller.J_hat"][-1], J)) < 0.03
    assert abs(_rel(res["controller.M_hat"][-1], 0.06)) < 0.03
    # it got there early, in the first spin-up, and stayed
    k1 = int(1.0 / 1e-3)
    assert abs(_rel(res["controller.J_hat"][k1:], J)).max() < 0.03


@pytest.mark.parametrize("J0_factor", [0.5, 1.5])
@pytest.mark.slow
def test_printed_slip_model_returns_the_observers_guess(J0_factor):
    """Eq. (24) as printed: the regression of tau_a - tau_f_hat on [w_a_dot, w_a] with tau_f_hat made
    from J_hat returns (nearly) J_hat itself. Same data, same gating as the variant, and J_hat stays
    within 5 % of J0 (measured +2.1 % and +1.3 %), i.e. 40 % or more away from J."""
    res = _spin_test(J0_factor, "paper")
    J_final = res["controller.J_hat"][-1]
    assert abs(_rel(J_final, J0_factor * J)) < 0.05
    assert abs(_rel(J_final, J)) > 0.4
    assert (res["controller.phase"] == 2).sum() > 5000  # it was fed plenty of slip data


@pytest.mark.parametrize("M", [0.06, 0.09])
@pytest.mark.slow
def test_identification_sequence_dry_then_snow_from_wrong_guesses(M):
    """One controller, never reset: 10 s of the paper's pulses on dry asphalt (no-slip model from
    J0 = 0.5 J, M0 = 0.06 kg), then 10 s of the spin test on snow. J_hat and M_hat within 3 %
    (measured at 0.06 kg: J +0.7 %, M -0.9 %; at 0.09 kg: J +0.6 %, M -1.0 %)."""
    ctrl = AntiSlipController(ControllerParameters(mode="open_loop", J0=0.5 * J, M0=0.06))
    run_closed_loop(None, None, PAPER_PULSES, 10.0, controller=ctrl,
                    plant=Plant(PlantParameters(M=M, surface="dry_asphalt", noise_seed=1)))
    assert ctrl.noslip_identified
    res = run_closed_loop(None, None, SPIN_TEST, 10.0, controller=ctrl,
                          plant=Plant(PlantParameters(M=M, surface="paper_snow", noise_seed=2)))
    assert abs(_rel(res["controller.J_hat"][-1], J)) < 0.03
    assert abs(_rel(res["controller.M_hat"][-1], M)) < 0.03


@pytest.mark.slow
def test_adaptive_paper_condition_gives_the_slip_model_no_data():
    """The honest limit: with the feedback on and the paper's 0.3 V command on snow, the slip is
    controlled within tens of milliseconds of each start, never reaches slip_on, and the slip model
    gets no sample: J_hat stays at J0. J is only identifiable from sustained deep slip."""
    J0 = 0.5 * J
    params = ControllerParameters(mode="adaptive", J0=J0, M0=0.06 + (J - J0) / R ** 2, noslip_samples=0)
    res = run_closed_loop(PlantParameters(surface="paper_snow", noise_seed=1), params, PAPER_PULSES, 10.0)
    assert (res["controller.phase"] == 2).sum() == 0
    assert res["controller.J_hat"][-1] == J0
