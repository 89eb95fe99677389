"""Measured wheel speed: noise level, reproducibility, encoder quantisation."""

import math

import numpy as np
import pytest

from antislip_fmu.physics.plant import Plant, PlantParameters


def measured(params, n=20000, u=0.3):
    plant = Plant(params)
    true, meas = [], []
    for k in range(n):
        plant.step(u, 1e-3, k * 1e-3)
        true.append(plant.w)
        meas.append(plant.w_meas)
    return np.array(true), np.array(meas)


def test_noise_has_the_papers_variance():
    true, meas = measured(PlantParameters(), n=20000)
    sigma_expected = math.sqrt(1e-6) / 3.183e-2  # 0.0314 rad/s
    noise = meas - true
    assert np.std(noise) == pytest.approx(sigma_expected, rel=0.03)  # 20000 samples: std error 0.5 %
    assert abs(np.mean(noise)) < 4 * sigma_expected / math.sqrt(noise.size)
    lag1 = np.corrcoef(noise[:-1], noise[1:])[0, 1]
    assert abs(lag1) < 0.03  # white


def test_noise_is_seeded_switchable_and_private():
    a = measured(PlantParameters(noise_seed=3), n=500)[1]
    b = measured(PlantParameters(noise_seed=3), n=500)[1]
    c = measured(PlantParameters(noise_seed=4), n=500)[1]
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    true, meas = measured(PlantParameters(noise_enabled=False), n=500)
    assert np.array_equal(true, meas)
    # two plants stepped alternately draw from their own generators
    p1, p2 = Plant(PlantParameters(noise_seed=3)), Plant(PlantParameters(noise_seed=3))
    interleaved = []
    for k in range(500):
        p1.step(0.3, 1e-3, k * 1e-3)
        p2.step(0.3, 1e-3, k * 1e-3)
        interleaved.append(p1.w_meas)
    assert np.array_equal(interleaved, a)


def test_encoder_quantises_to_whole_pulses_per_step():
    true, meas = measured(PlantParameters(noise_enabled=False, encoder_ppr=2000), n=2000)
    resolution = 2 * math.pi / (2000 * 1e-3)  # 3.14 rad/s at 1 ms
    pulses = meas / resolution
    np.testing.assert_allclose(pulses, np.round(pulses), atol=1e-9)
    # averaged over 100 ms the count difference equals the mean speed
    window = 100
    mean_true = np.convolve(true, np.ones(window) / window, "valid")
    mean_meas = np.convolve(meas, np.ones(window) / window, "valid")
    assert np.max(np.abs(mean_true - mean_meas)[10:]) < 2 * resolution / window + 0.5
