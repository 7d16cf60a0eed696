"""The separately testable steps of the Tsai calibration (vision.tsai submodules)."""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest

from wmr_opt.errors import CalibrationError
from wmr_opt.vision.model import Calibration
from wmr_opt.vision.sensor import pixel_to_sensor, rotation_from_rpy
from wmr_opt.vision.synthetic import PAPER_CAMERA, overhead_camera, visible_grid
from wmr_opt.vision.tsai import (
    DEGENERATE_CORR,
    DEGENERATE_TILT_DEG,
    _free_mask,
    is_degenerate,
    linear_f_tz,
    refine_full,
    shift_for_ty,
    stage1,
    tilt_deg,
    weighted_covariance,
)
from wmr_opt.vision.tsai.driver import (
    basic_calibration,
    has_diverged,
    rejection_warning,
    stage1_with_origin,
)
from wmr_opt.vision.tsai.refine import distorted_residuals


@pytest.fixture(scope="module")
def scene():
    """Noise-free view of the paper's camera at 30 deg tilt: truth, world, pixels, sensor."""
    truth = overhead_camera(30.0)
    world = visible_grid(truth, 20.0)
    pixels = truth.world_to_pixel(world)
    sensor = pixel_to_sensor(pixels, PAPER_CAMERA, PAPER_CAMERA.Cx_px, PAPER_CAMERA.Cy_px,
                             1.0)
    return truth, world, pixels, sensor


def test_tilt_is_the_angle_between_target_and_image_normals():
    assert tilt_deg(np.eye(3)) == 0.0
    assert tilt_deg(rotation_from_rpy(math.radians(30.0), 0.0, 0.0)) == pytest.approx(30.0)
    # a camera on the other side of the target: the same plane, the same tilt
    assert tilt_deg(rotation_from_rpy(math.radians(150.0), 0.0, 0.0)) == pytest.approx(30.0)
    # rounding that puts |r9| just above 1 must not fail
    R = np.eye(3)
    R[2, 2] = 1.0 + 1e-15
    assert tilt_deg(R) == 0.0


def test_degeneracy_by_tilt_or_correlation():
    assert is_degenerate(DEGENERATE_TILT_DEG - 0.1, math.nan)
    assert not is_degenerate(DEGENERATE_TILT_DEG + 0.1, math.nan)
    assert is_degenerate(30.0, -(DEGENERATE_CORR + 1e-4))
    assert not is_degenerate(30.0, 0.5)


def test_weighted_covariance_of_a_straight_line_fit():
    """y = a + b t: the textbook s^2 (J^T J)^-1, with rejected points left out of the dof."""
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 1.0, 20)
    J1 = np.column_stack([np.ones_like(t), t])
    r = rng.normal(0.0, 0.1, 40)  # X then Y residuals of 20 "points"
    J = np.vstack([J1, J1])
    weights = np.ones(20)
    weights[:3] = 0.0
    w2 = np.concatenate([weights, weights])
    cov, condition = weighted_covariance(r, J, weights)
    JtWJ = J.T @ (J * w2[:, None])
    expected = np.sum(w2 * r * r) / (2 * 17 - 2) * np.linalg.inv(JtWJ)
    np.testing.assert_allclose(cov, expected, rtol=1e-12)
    norms = np.sqrt(np.diag(JtWJ))
    assert condition == pytest.approx(np.linalg.cond(JtWJ / np.outer(norms, norms)))


def test_shift_for_ty_picks_the_point_farthest_along_sensor_y(scene):
    _, world, _, sensor = scene
    shift = shift_for_ty(world + [0.0, 0.0, 5.0], sensor)
    far = int(np.argmax(np.abs(sensor[:, 1])))
    np.testing.assert_array_equal(shift, [world[far, 0], world[far, 1], 0.0])


def test_stage1_with_origin_keeps_a_good_origin(scene):
    truth, world, _, sensor = scene
    warnings: list[str] = []
    s1, shift = stage1_with_origin(world, sensor, warnings)
    assert warnings == []
    np.testing.assert_array_equal(shift, [0.0, 0.0, 0.0])
    assert s1.Ty_mm == pytest.approx(truth.T_mm[1], rel=1e-9)
    # R up to the handedness that Stage 2 settles (r3, r6, r7, r8 change sign)
    np.testing.assert_allclose(np.abs(s1.R), np.abs(truth.R), atol=1e-9)


def test_stage1_with_origin_moves_an_origin_on_the_cameras_y0_plane(scene):
    truth, world, pixels, _ = scene
    R, T = truth.R, truth.T_mm
    o = np.array([150.0, 0.0, 0.0])
    o[1] = -(R[1, 0] * o[0] + T[1]) / R[1, 1]  # camera y of o is 0: Ty = 0 with origin o
    noisy = pixels + np.random.default_rng(0).normal(0.0, 0.15, pixels.shape)
    sensor = pixel_to_sensor(noisy, PAPER_CAMERA, PAPER_CAMERA.Cx_px, PAPER_CAMERA.Cy_px,
                             1.0)
    warnings: list[str] = []
    s1, shift = stage1_with_origin(world - o, sensor, warnings)
    assert len(warnings) == 1 and "origin moved" in warnings[0]
    assert shift[2] == 0.0 and np.hypot(shift[0], shift[1]) > 0
    np.testing.assert_allclose(np.abs(s1.R), np.abs(truth.R), atol=1e-3)
    # Stage 1 of world - o - shift: Ty is the camera y of the new origin, far from 0
    assert s1.Ty_mm == pytest.approx((R @ (o + shift) + T)[1], rel=1e-3)
    assert abs(s1.Ty_mm) > 0.05 * float(np.ptp(world[:, :2], axis=0).max())


def test_basic_calibration_recovers_a_noise_free_camera_with_any_origin(scene):
    truth, world, _, sensor = scene
    ones = np.ones(len(world))
    for shift in (np.zeros(3), np.array([40.0, -25.0, 0.0])):
        s1 = stage1(world - shift, sensor, ones)
        cal = basic_calibration(world, sensor, s1, shift, PAPER_CAMERA, ones, None, "casadi")
        assert cal.f_mm == pytest.approx(truth.f_mm, rel=1e-6)
        assert cal.kappa1_per_mm2 == pytest.approx(truth.kappa1_per_mm2, rel=1e-5)
        np.testing.assert_allclose(cal.T_mm, truth.T_mm, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(cal.R, truth.R, atol=1e-9)


def test_basic_calibration_holds_a_given_f(scene):
    truth, world, _, sensor = scene
    ones = np.ones(len(world))
    s1 = stage1(world, sensor, ones)
    for solver in ("casadi", "willson"):
        cal = basic_calibration(world, sensor, s1, np.zeros(3), PAPER_CAMERA, ones, 9.0,
                                solver)
        assert cal.f_mm == 9.0
        assert cal.T_mm[2] > truth.T_mm[2]  # a longer f is traded for a larger Tz


def test_linear_f_tz_takes_the_other_rotation_solution(scene, caplog):
    """Stage 1 cannot tell the two handednesses apart; the sign of the linear f can."""
    truth, world, _, sensor = scene
    flipped = []
    for target in (world, world * np.array([1.0, -1.0, 1.0])):  # and its mirror image
        s1 = stage1(target, sensor, np.ones(len(world)))
        caplog.clear()
        with caplog.at_level(logging.DEBUG, logger="wmr_opt.vision.tsai"):
            s1_used, f0, _ = linear_f_tz(target, sensor, s1)
        flipped.append(any("other rotation solution" in r.message for r in caplog.records))
        assert f0 > 0
        assert flipped[-1] == (not np.allclose(s1_used.R, s1.R))
        np.testing.assert_allclose(np.linalg.det(s1_used.R), 1.0, atol=1e-12)
        if target is world:
            np.testing.assert_allclose(s1_used.R, truth.R, atol=1e-9)
            # kappa1 = 0 in the linear step: f is biased (measured 7.62 mm), not far off
            assert 0.9 * truth.f_mm < f0 < truth.f_mm
    assert sorted(flipped) == [False, True]  # exactly one of the two needs the other solution


def test_rejection_warning_lists_the_rejected_points():
    assert rejection_warning(np.ones(7)) is None
    weights = np.ones(30)
    weights[[2, 11]] = 0.0
    assert rejection_warning(weights) == "rejected 2 point(s) beyond 3 sigma: [2, 11]"
    assert rejection_warning(np.zeros(30)).endswith(f"{list(range(20))}")


def test_has_diverged(scene):
    truth, world, _, _ = scene
    assert not has_diverged(truth, world)
    x = truth.parameter_vector.copy()
    x[6] = -x[6]
    assert has_diverged(Calibration.from_parameter_vector(PAPER_CAMERA, x), world)
    x = truth.parameter_vector.copy()
    x[5] = -x[5]  # target behind the camera
    assert has_diverged(Calibration.from_parameter_vector(PAPER_CAMERA, x), world)
    x = truth.parameter_vector.copy()
    x[7] = math.nan
    assert has_diverged(Calibration.from_parameter_vector(PAPER_CAMERA, x), world)


def test_distorted_residuals_match_the_calibration_model(scene):
    truth, world, pixels, _ = scene
    rng = np.random.default_rng(5)
    observed = pixels + rng.normal(0.0, 0.2, pixels.shape)
    x = truth.parameter_vector.copy()
    x[8] = 2e-5
    x[9] += 1.5
    cal = Calibration.from_parameter_vector(PAPER_CAMERA, x)
    r, s = distorted_residuals(world, observed, PAPER_CAMERA, x)
    np.testing.assert_allclose(r, (cal.world_to_pixel(world) - observed).T.ravel(),
                               atol=1e-9)
    assert s.shape == (len(world),) and np.all((s > 0) & (s < 1))  # kappa1 > 0: barrel


def test_refine_full_refuses_a_start_beyond_the_distortion_fold(scene):
    truth, world, pixels, _ = scene
    x0 = truth.parameter_vector.copy()
    x0[7] = -0.05  # about half the points beyond the fold
    free = _free_mask(full=True, free_centre=False, kappa2=False, fixed_f=False)
    with pytest.raises(CalibrationError, match="distortion fold"):
        refine_full(world, pixels, PAPER_CAMERA, x0, free)


def test_refine_full_with_fewer_residuals_than_parameters(scene):
    """5 points (10 residuals), 11 free parameters: the trust-region method still descends."""
    truth, world, pixels, _ = scene
    pick = np.linspace(0, len(world) - 1, 5).astype(int)
    w, p = world[pick], pixels[pick] + [[0.1, -0.1]] * 5
    free = _free_mask(full=True, free_centre=True, kappa2=True, fixed_f=False)
    assert free.sum() == 11
    x0 = truth.parameter_vector
    x = refine_full(w, p, PAPER_CAMERA, x0, free)
    before = np.sum(distorted_residuals(w, p, PAPER_CAMERA, x0)[0] ** 2)
    after = np.sum(distorted_residuals(w, p, PAPER_CAMERA, x)[0] ** 2)
    assert np.all(np.isfinite(x))
    assert after < 1e-3 * before
