"""Floor localisation on synthetic overhead scenes (the paper's camera) vs OpenCV."""

from __future__ import annotations

import numpy as np
import pytest

from wmr_opt.errors import CalibrationError
from wmr_opt.vision.homography import HomographyCalibration
from wmr_opt.vision.localize import (
    floor_to_pixel,
    pixel_to_floor,
    position_std_mm,
    rms_error_modes_mm2,
    rms_error_quantiles_mm,
)
from wmr_opt.vision.model import Calibration
from wmr_opt.vision.synthetic import (
    PAPER_CAMERA,
    opencv_floor_positions,
    overhead_camera,
    rms_floor_error_mm,
    visible_grid,
)
from wmr_opt.vision.tsai import _free_mask, calibrate, refine_full

NOISE_PX = 0.15
TRIALS = 60


@pytest.mark.parametrize("tilt_deg", [2.0, 10.0, 30.0])
def test_floor_localisation_vs_opencv(tilt_deg):
    truth = overhead_camera(tilt_deg)
    world = visible_grid(truth, 20.0)
    test = visible_grid(truth, 7.0)
    test_px = truth.world_to_pixel(test)
    rng = np.random.default_rng(int(tilt_deg * 10))
    ours, rival, ours_obs, rival_obs = [], [], [], []
    for _ in range(TRIALS):
        pixels = truth.world_to_pixel(world) + rng.normal(0, NOISE_PX, (len(world), 2))
        observed = test_px + rng.normal(0, NOISE_PX, test_px.shape)
        cal = calibrate(world, pixels, PAPER_CAMERA, full=True, free_centre=False)
        if tilt_deg < 15:
            assert isinstance(cal, HomographyCalibration)
            assert "degenerate" in cal.diagnostics.warnings[0]
        else:
            assert isinstance(cal, Calibration)
        ours.append(rms_floor_error_mm(pixel_to_floor(cal, test_px), test))
        ours_obs.append(rms_floor_error_mm(pixel_to_floor(cal, observed), test))
        rival.append(rms_floor_error_mm(opencv_floor_positions(world, pixels, test_px), test))
        rival_obs.append(rms_floor_error_mm(opencv_floor_positions(world, pixels, observed), test))
    ours, rival = np.array(ours), np.array(rival)
    ours_obs, rival_obs = np.array(ours_obs), np.array(rival_obs)
    # calibration-induced error (noise-free test pixels): no worse than OpenCV
    assert np.median(ours) <= np.median(rival)
    assert np.percentile(ours, 95) <= 1.05 * np.percentile(rival, 95)
    # localising observed (noisy) pixels: no worse than OpenCV, no catastrophic tails
    assert np.median(ours_obs) <= np.median(rival_obs)
    assert np.percentile(ours_obs, 95) <= 1.5 * np.median(ours_obs)
    assert ours.max() < 0.1  # mm; no trial goes astray


def test_calibration_only_tail_is_the_predicted_statistics_at_30_deg():
    """The spread of the calibration-induced floor error (noise-free test pixels) at 30 deg.

    Every trial must end at the global minimum (the same cost as a fit started at the true
    parameters), and the p95 / median of the per-trial RMS floor error must lie inside the
    sampling band that the first-order error modes of the calibration covariance predict
    for this number of trials. Trials that went astray (a wrong minimum, a kappa1 that ran
    off) would put the ratio far above that band.
    """
    trials = 200
    truth = overhead_camera(30.0)
    world = visible_grid(truth, 20.0)
    test = visible_grid(truth, 7.0)
    test_px = truth.world_to_pixel(test)
    free = _free_mask(full=True, free_centre=False, kappa2=False, fixed_f=False)
    rng = np.random.default_rng(2024)
    errors = []
    cal = None
    for _ in range(trials):
        pixels = truth.world_to_pixel(world) + rng.normal(0, NOISE_PX, (len(world), 2))
        cal = calibrate(world, pixels, PAPER_CAMERA, full=True, free_centre=False)
        assert isinstance(cal, Calibration)
        errors.append(rms_floor_error_mm(pixel_to_floor(cal, test_px), test))
        from_truth = Calibration.from_parameter_vector(
            PAPER_CAMERA, refine_full(world, pixels, PAPER_CAMERA, truth.parameter_vector,
                                      free), 1.0)
        sse = cal.error_stats(world, pixels)[0].sse_px2
        assert sse <= from_truth.error_stats(world, pixels)[0].sse_px2 + 1e-9
    errors = np.array(errors)
    ratio = np.percentile(errors, 95) / np.median(errors)
    # the predicted distribution, from the last fit's covariance
    modes = rms_error_modes_mm2(cal, test_px)
    median, p95 = rms_error_quantiles_mm(cal, test_px)
    assert 1.3 < p95 / median < 1.7  # 8 unequal modes (measured 1.507)
    # The prediction comes from one fit's covariance (its residual variance and Jacobian
    # vary from fit to fit) and the Monte Carlo median of 200 trials spreads by +-7 % at
    # 99.8 % on its own: over seeds 2024, 1, 2 the two differed by 3.5, 0.8 and 13.7 %, so
    # 20 % is the tightest bound the first-order prediction reliably meets here.
    assert median == pytest.approx(np.median(errors), rel=0.2)
    draws = np.sqrt((np.random.default_rng(1).standard_normal((2000, trials, modes.size)) ** 2)
                    @ modes)
    band = np.percentile(np.percentile(draws, 95, axis=1) / np.median(draws, axis=1),
                         [0.1, 99.9])
    assert band[0] <= ratio <= band[1], (ratio, band)
    assert errors.max() < 2.0 * p95


def test_round_trip_floor_pixel_floor():
    truth = overhead_camera(30.0)
    floor = visible_grid(truth, 10.0)[:, :2]
    for height in (0.0, 35.0):
        px = floor_to_pixel(truth, floor, height)
        np.testing.assert_allclose(pixel_to_floor(truth, px, height), floor, atol=1e-8)


def test_marker_height_moves_the_ray():
    truth = overhead_camera(30.0)
    floor = np.array([[100.0, 80.0], [150.0, 60.0]])
    # a point 40 mm above the floor, seen in the image, is not where a floor point would be
    px = floor_to_pixel(truth, floor, 40.0)
    assert np.linalg.norm(pixel_to_floor(truth, px, 0.0) - floor, axis=1).min() > 5.0
    # the world point itself is at zw = +40 (camera above a z-up floor)
    world = np.column_stack([floor, [40.0, 40.0]])
    np.testing.assert_allclose(truth.world_to_pixel(world), px, atol=1e-9)


def test_homography_refuses_marker_height_and_fixed_f_allows_it():
    truth = overhead_camera(2.0)
    world = visible_grid(truth, 20.0)
    rng = np.random.default_rng(3)
    pixels = truth.world_to_pixel(world) + rng.normal(0, NOISE_PX, (len(world), 2))
    cal = calibrate(world, pixels, PAPER_CAMERA, full=True, free_centre=False)
    assert isinstance(cal, HomographyCalibration)
    with pytest.raises(CalibrationError, match="height"):
        pixel_to_floor(cal, pixels[:3], 30.0)
    fixed = calibrate(world, pixels, PAPER_CAMERA, full=True, free_centre=False,
                      fixed_f_mm=7.96)
    assert isinstance(fixed, Calibration) and fixed.f_mm == 7.96
    assert fixed.T_mm[2] == pytest.approx(truth.T_mm[2], rel=0.01)
    marker = np.array([[110.0, 95.0]])
    px = truth.world_to_pixel(np.array([[110.0, 95.0, 30.0]]))
    assert np.linalg.norm(pixel_to_floor(fixed, px, 30.0) - marker) < 0.5


@pytest.mark.parametrize("tilt_deg", [2.0, 30.0])
def test_predicted_std_matches_monte_carlo(tilt_deg):
    """The std predicted from the covariance agrees with the scatter over repeated fits."""
    truth = overhead_camera(tilt_deg)
    world = visible_grid(truth, 20.0)
    probe = np.array([[60.0, 40.0], [120.0, 90.0], [200.0, 150.0]])
    probe_px = floor_to_pixel(truth, probe)
    rng = np.random.default_rng(7)
    estimates, predicted = [], []
    for _ in range(40):
        pixels = truth.world_to_pixel(world) + rng.normal(0, NOISE_PX, (len(world), 2))
        cal = calibrate(world, pixels, PAPER_CAMERA, full=True, free_centre=False)
        estimates.append(pixel_to_floor(cal, probe_px))
        predicted.append(position_std_mm(cal, probe_px))
    scatter = np.sqrt(np.sum(np.var(np.array(estimates), axis=0), axis=1))
    # A 2-D scatter from 40 fits has a sampling spread of about 9 % (1 sigma, chi-square
    # with 39 dof per axis, the axes' variances split 25/75 to 45/55 here); over seeds 7,
    # 1-4 and both tilts the 30 ratios scatter / predicted lay in 0.81-1.19. 27 % is 3
    # sigma of that spread: a covariance off by a third (e.g. a missing parameter) fails.
    np.testing.assert_allclose(np.mean(predicted, axis=0), scatter, rtol=0.27)
