"""The CasADi expressions against the NumPy model and finite differences."""

from __future__ import annotations

import numpy as np
import pytest

from wmr_opt.vision import nlp
from wmr_opt.vision.model import Calibration
from wmr_opt.vision.sensor import distort, distortion_ratio, undistort
from wmr_opt.vision.synthetic import PAPER_CAMERA, overhead_camera, visible_grid
from wmr_opt.vision.tsai import calibrate, refine_full


@pytest.fixture(scope="module")
def scene():
    truth = overhead_camera(30.0)
    world = visible_grid(truth, 25.0)
    rng = np.random.default_rng(2)
    pixels = truth.world_to_pixel(world) + rng.normal(0, 0.2, (len(world), 2))
    x = truth.parameter_vector
    x[8] = 2e-5  # exercise kappa2 too
    x[9] += 1.5
    return Calibration.from_parameter_vector(PAPER_CAMERA, x), world, pixels


def test_residuals_match_numpy(scene):
    cal, world, pixels = scene
    n = len(world)
    consts = [PAPER_CAMERA.dpx_mm, PAPER_CAMERA.dy_mm, 1.0]
    r, _ = nlp.residual_jacobian(n)(cal.parameter_vector, world, pixels, consts)
    expected = (cal.world_to_pixel(world) - pixels).T.ravel()
    np.testing.assert_allclose(np.asarray(r).ravel(), expected, atol=1e-9)


def test_jacobians_match_finite_differences(scene):
    cal, world, pixels = scene
    n = len(world)
    consts = [PAPER_CAMERA.dpx_mm, PAPER_CAMERA.dy_mm, 1.0]
    x = cal.parameter_vector
    _, J = nlp.residual_jacobian(n)(x, world, pixels, consts)
    J = np.asarray(J)
    s0 = distortion_ratio(cal.world_to_undistorted_sensor(world), x[7], x[8]).ravel()
    J_at = nlp.residual_jacobian_at(n)(x, world, pixels, consts, s0).full()
    np.testing.assert_allclose(J_at, J, rtol=1e-9, atol=1e-9 * np.abs(J).max())
    steps = np.array([1e-6, 1e-6, 1e-6, 1e-4, 1e-4, 1e-3, 1e-5, 1e-8, 1e-9, 1e-5, 1e-5])
    for k, h in enumerate(steps):
        xp, xm = x.copy(), x.copy()
        xp[k] += h
        xm[k] -= h
        fd = ((Calibration.from_parameter_vector(PAPER_CAMERA, xp).world_to_pixel(world)
               - Calibration.from_parameter_vector(PAPER_CAMERA, xm).world_to_pixel(world))
              / (2 * h)).T.ravel()
        np.testing.assert_allclose(J[:, k], fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max() + 1e-9)


def test_distort_inverts_undistort():
    rng = np.random.default_rng(0)
    sensor_d = rng.uniform(-3, 3, (1000, 2))
    for k1, k2 in ((0.003946, 0.0), (-6e-4, 0.0), (0.002, -1e-5)):
        np.testing.assert_allclose(distort(undistort(sensor_d, k1, k2), k1, k2), sensor_d,
                                   atol=1e-12)


def test_lm_and_ipopt_agree(reference_data):
    data = np.loadtxt(reference_data / "calibration" / "tsai" / "cc_cd.dat")
    from wmr_opt.vision.sensor import CameraConstants

    camera = CameraConstants(576, 576, 0.023, 0.023, 258.0, 204.0, 1.0)
    lm = calibrate(data[:, :3], data[:, 3:], camera, full=True, fallback=False, solver="lm")
    ip = calibrate(data[:, :3], data[:, 3:], camera, full=True, fallback=False,
                   solver="ipopt")
    rms_lm = lm.error_stats(data[:, :3], data[:, 3:])[0].rms_px
    rms_ip = ip.error_stats(data[:, :3], data[:, 3:])[0].rms_px
    assert rms_lm == pytest.approx(rms_ip, rel=1e-6)
    assert lm.f_mm == pytest.approx(ip.f_mm, rel=1e-3)  # the valley is flat
    np.testing.assert_allclose(lm.R, ip.R, atol=1e-5)


def test_refine_full_recovers_truth_without_noise():
    truth = overhead_camera(30.0)
    world = visible_grid(truth, 20.0)
    pixels = truth.world_to_pixel(world)
    x0 = truth.parameter_vector.copy()
    x0[6] *= 1.05
    x0[5] *= 1.05
    x0[7] = 0.0
    free = np.ones(11, bool)
    free[8:] = False
    x = refine_full(world, pixels, PAPER_CAMERA, x0, free)
    np.testing.assert_allclose(x, truth.parameter_vector, rtol=1e-6, atol=1e-9)
