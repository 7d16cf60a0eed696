"""Tsai calibration against Willson's reference data (cc_cd.dat) and error cases."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from wmr_opt.errors import CalibrationError
from wmr_opt.vision.sensor import CameraConstants, rotation_from_rpy, rpy_from_rotation
from wmr_opt.vision.tsai import calibrate

STAR_I = CameraConstants(576, 576, 0.023, 0.023, 258.0, 204.0, 1.0)

# Willson's ccal (basic) run on cc_cd.dat, CCAL.LOG
BASIC_R = np.array([[0.034658, -0.937689, 0.345743],
                    [0.995289, 0.063727, 0.073063],
                    [-0.090543, 0.341582, 0.935481]])
BASIC_TX, BASIC_TY, BASIC_TZ, BASIC_F = 152.194102, -70.609515, 5375.732834, 220.222296
BASIC_KAPPA1 = -5.393556e-4
BASIC_RPY_DEG = (20.059182, 5.194842, 88.005639)
BASIC_DIST = {"mean_px": 0.131654, "std_px": 0.071045, "max_px": 0.370579, "sse_px2": 2.232979}
BASIC_UND = {"mean_px": 0.128330, "std_px": 0.068395, "max_px": 0.358776, "sse_px2": 2.109967}


@pytest.fixture(scope="module")
def cc_data(reference_data):
    data = np.loadtxt(reference_data / "calibration" / "tsai" / "cc_cd.dat")
    return data[:, :3], data[:, 3:]


@pytest.fixture(scope="module")
def basic(cc_data):
    return calibrate(*cc_data, STAR_I, fallback=False)


@pytest.fixture(scope="module")
def full(cc_data):
    return calibrate(*cc_data, STAR_I, full=True, fallback=False)


def test_basic_reproduces_willson_R_Tx_Ty(basic):
    # printed to 6 decimals: agreement within rounding (5e-7) plus 5e-7
    np.testing.assert_allclose(basic.R, BASIC_R, atol=1e-6, rtol=0)
    assert basic.T_mm[0] == pytest.approx(BASIC_TX, abs=1e-6)
    assert basic.T_mm[1] == pytest.approx(BASIC_TY, abs=1e-6)
    angles = [math.degrees(a) for a in basic.rpy_rad]
    np.testing.assert_allclose(angles, BASIC_RPY_DEG, atol=1e-6, rtol=0)


def test_basic_f_tz_within_valley_tolerance(basic):
    assert basic.f_mm == pytest.approx(BASIC_F, rel=0.02)
    assert basic.T_mm[2] == pytest.approx(BASIC_TZ, rel=0.02)
    assert basic.kappa1_per_mm2 == pytest.approx(BASIC_KAPPA1, rel=0.02)
    # the ratio Tz / f is what the data determine
    assert basic.T_mm[2] / basic.f_mm == pytest.approx(24.410484, rel=2e-4)


def test_error_statistics_reproduce_willson_at_his_parameters(basic, cc_data):
    """The error-statistics code matches Willson's cal_eval.c to his printed digits."""
    T = basic.T_mm.copy()
    T[2] = BASIC_TZ
    willson = replace(basic, f_mm=BASIC_F, T_mm=T, kappa1_per_mm2=BASIC_KAPPA1)
    dist, und = willson.error_stats(*cc_data)
    for key, value in BASIC_DIST.items():
        assert getattr(dist, key) == pytest.approx(value, abs=1.5e-6), key
    for key, value in BASIC_UND.items():
        assert getattr(und, key) == pytest.approx(value, abs=1.5e-6), key


def test_basic_error_statistics_to_1e4(basic, cc_data):
    dist, und = basic.error_stats(*cc_data)
    for key in ("mean_px", "std_px"):
        assert getattr(dist, key) == pytest.approx(BASIC_DIST[key], abs=1e-4), key
        assert getattr(und, key) == pytest.approx(BASIC_UND[key], abs=1e-4), key
    n = len(cc_data[0])
    assert dist.rms_px == pytest.approx(math.sqrt(BASIC_DIST["sse_px2"] / n), abs=1e-4)
    assert und.rms_px == pytest.approx(math.sqrt(BASIC_UND["sse_px2"] / n), abs=1e-4)
    # Our NLP reaches a lower value of Willson's own objective (undistorted sse) than his
    # Levenberg-Marquardt stopping point: it is at the bottom of the flat f-Tz valley.
    assert und.sse_px2 <= BASIC_UND["sse_px2"]


@pytest.fixture(scope="module")
def basic_willson(cc_data):
    return calibrate(*cc_data, STAR_I, fallback=False, stage2_solver="willson")


def test_willson_stage2_reproduces_all_error_statistics_to_1e4(basic_willson, cc_data):
    """MINPACK lmdif with ccal's residuals and tolerances stops where ccal stops."""
    dist, und = basic_willson.error_stats(*cc_data)
    for key, value in BASIC_DIST.items():
        assert getattr(dist, key) == pytest.approx(value, abs=1e-4), key
    for key, value in BASIC_UND.items():
        assert getattr(und, key) == pytest.approx(value, abs=1e-4), key
    # the stopping point itself, not only the statistics (measured: 4e-6 relative)
    assert basic_willson.f_mm == pytest.approx(BASIC_F, rel=1e-4)
    assert basic_willson.T_mm[2] == pytest.approx(BASIC_TZ, rel=1e-4)
    assert basic_willson.kappa1_per_mm2 == pytest.approx(BASIC_KAPPA1, rel=1e-4)
    np.testing.assert_allclose(basic_willson.R, BASIC_R, atol=1e-6, rtol=0)


def test_default_stage2_goes_further_down_the_valley(basic, basic_willson, cc_data):
    """The CasADi NLP ends lower on Willson's objective than his lmdif stopping point."""
    _, und_casadi = basic.error_stats(*cc_data)
    _, und_willson = basic_willson.error_stats(*cc_data)
    assert und_casadi.sse_px2 < und_willson.sse_px2
    assert basic.f_mm > basic_willson.f_mm  # further along the f-Tz valley
    assert basic.T_mm[2] / basic.f_mm == pytest.approx(
        basic_willson.T_mm[2] / basic_willson.f_mm, rel=2e-4)


def test_willson_stage2_with_fixed_f(cc_data):
    cal = calibrate(*cc_data, STAR_I, fixed_f_mm=270.0, stage2_solver="willson")
    ref = calibrate(*cc_data, STAR_I, fixed_f_mm=270.0)
    assert cal.f_mm == 270.0
    assert cal.T_mm[2] == pytest.approx(ref.T_mm[2], rel=1e-5)
    with pytest.raises(CalibrationError, match="stage2_solver"):
        calibrate(*cc_data, STAR_I, stage2_solver="steepest")


def test_full_refinement_rms(full, cc_data):
    dist, _ = full.error_stats(*cc_data)
    assert dist.rms_px <= 0.1102
    # The data are fixed, so the fit is deterministic: the NLP lands on the same minimum
    # (Cx 261.8531, Cy 211.5795) from Willson's stage-2 start as from ours, to 1e-10 px; 0.01 px
    # leaves room for solver tolerances on other platforms.
    assert full.Cx_px == pytest.approx(261.8531, abs=0.01)
    assert full.Cy_px == pytest.approx(211.5795, abs=0.01)
    # Willson's ccal_fo (Cx 262.156687, Cy 211.703998; truth 262, 212) stops his lmdif at a
    # slightly higher SSE, 0.30 and 0.12 px away along the f-Tz valley: a tenth of the 1-sigma
    # (2.7, 1.1 px) of the centre; the bounds leave 0.05 px / 0.03 px over what is measured.
    assert full.Cx_px == pytest.approx(262.156687, abs=0.35)
    assert full.Cy_px == pytest.approx(211.703998, abs=0.15)


def test_diagnostics_covariance_and_degeneracy(full):
    d = full.diagnostics
    # README: 1-sigma about 14 mm on f and 344 mm on Tz, corr about 1.0000. The covariance is
    # a deterministic function of the fixed data at the converged fit (13.979 and 343.82, the
    # same to 1e-9 from either stage-2 start): 0.5 % covers the README's rounding and solver
    # tolerances; dropping a tenth of the points moves both by 7 %.
    assert d.std("f_mm") == pytest.approx(13.98, rel=0.005)
    assert d.std("Tz_mm") == pytest.approx(343.8, rel=0.005)
    assert abs(d.corr_f_Tz) > 0.999
    assert d.degenerate
    assert any("degenerate" in w for w in d.warnings)
    assert d.condition_number > 1e4
    assert 15.0 < d.tilt_deg < 25.0


def test_fixed_f_holds_f(cc_data):
    cal = calibrate(*cc_data, STAR_I, full=True, fixed_f_mm=270.0)
    assert cal.f_mm == 270.0
    assert cal.diagnostics.method == "fixed-f"
    assert "f_mm" not in cal.diagnostics.parameter_names
    # with f at its true value, Tz lands near the true 6600 mm
    assert cal.T_mm[2] == pytest.approx(6600.0, rel=0.02)


def test_rpy_round_trip():
    R = rotation_from_rpy(0.3, -0.2, 1.4)
    np.testing.assert_allclose(rpy_from_rotation(R), (0.3, -0.2, 1.4), atol=1e-12)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)


def test_robust_options_resist_an_outlier(cc_data):
    world, pixels = cc_data
    bad = pixels.copy()
    bad[17] += (6.0, -4.0)
    plain = calibrate(world, bad, STAR_I, full=True, fallback=False)
    reference = calibrate(world, pixels, STAR_I, full=True, fallback=False)
    for robust in ("huber", "3sigma"):
        cal = calibrate(world, bad, STAR_I, full=True, robust=robust, fallback=False)
        err_robust = np.abs(cal.T_mm[:2] - reference.T_mm[:2]).max()
        err_plain = np.abs(plain.T_mm[:2] - reference.T_mm[:2]).max()
        assert err_robust < 0.5 * err_plain, robust
    rejected = calibrate(world, bad, STAR_I, full=True, robust="3sigma", fallback=False)
    assert not rejected.diagnostics.inliers[17]


def test_error_cases(cc_data):
    world, pixels = cc_data
    with pytest.raises(CalibrationError, match="at least 5"):
        calibrate(world[:4], pixels[:4], STAR_I)
    nan = pixels.copy()
    nan[3, 0] = np.nan
    with pytest.raises(CalibrationError, match="NaN"):
        calibrate(world, nan, STAR_I)
    line = world.copy()
    line[:, 1] = 2.0 * line[:, 0]
    with pytest.raises(CalibrationError, match="collinear"):
        calibrate(line, pixels, STAR_I)
    bumpy = world.copy()
    bumpy[5, 2] = 3.0
    with pytest.raises(CalibrationError, match="coplanar"):
        calibrate(bumpy, pixels, STAR_I)
    with pytest.raises(CalibrationError, match="shape"):
        calibrate(world, pixels[:-1], STAR_I)


def test_origin_on_the_optical_axis_is_shifted(full, cc_data):
    """Move the world origin onto the camera's y = 0 plane: Stage 1 must still work."""
    world, pixels = cc_data
    # the world point whose camera y is 0 (on the line through the optical axis)
    R, T = full.R, full.T_mm
    # choose an origin o in the target plane with (R o + T)_y = 0, inside the target
    o = np.array([100.0, 0.0, 0.0])
    o[1] = -(R[1, 0] * o[0] + T[1]) / R[1, 1]
    moved = world - o
    cal = calibrate(moved, pixels, STAR_I, full=True, fallback=False)
    assert any("origin" in w for w in cal.diagnostics.warnings)
    back = calibrate(world, pixels, STAR_I, full=True, fallback=False)
    np.testing.assert_allclose(cal.world_to_pixel(moved), back.world_to_pixel(world),
                               atol=1e-3)


def test_mirrored_target_takes_the_other_rotation_solution(cc_data, caplog):
    """y -> -y puts the camera on the other side of the target: f < 0 at first, flipped."""
    world, pixels = cc_data
    mirrored = world * np.array([1.0, -1.0, 1.0])
    with caplog.at_level("DEBUG", logger="wmr_opt.vision.tsai"):
        cal = calibrate(mirrored, pixels, STAR_I, full=True, fallback=False)
    assert any("other rotation solution" in r.message for r in caplog.records)
    assert cal.f_mm > 0 and cal.camera_centre_mm[2] > 0
    assert cal.error_stats(mirrored, pixels)[0].rms_px <= 0.1102
    np.testing.assert_allclose(np.linalg.det(cal.R), 1.0, atol=1e-12)


def test_degenerate_tilt_without_fallback_warns():
    from wmr_opt.vision.synthetic import PAPER_CAMERA, overhead_camera, visible_grid

    truth = overhead_camera(2.0)
    world = visible_grid(truth, 20.0)
    for seed in range(6):
        rng = np.random.default_rng(seed)
        pixels = truth.world_to_pixel(world) + rng.normal(0, 0.15, (len(world), 2))
        cal = calibrate(world, pixels, PAPER_CAMERA, full=True, free_centre=False,
                        fallback=False)
        d = cal.diagnostics
        assert d.degenerate and d.tilt_deg < 15.0
        assert any("not separately observable" in w for w in d.warnings)
        # f is unreliable: a large predicted 1-sigma, or far from the true 7.96 mm
        assert d.std("f_mm") > 0.1 * cal.f_mm or abs(cal.f_mm - 7.96) > 0.5 * 7.96


def test_target_plane_off_zero_is_shifted(cc_data, full):
    """A target in the plane zw = 12 mm (not 0): same image residuals, Tz moves by R z."""
    world, pixels = cc_data
    raised = world + np.array([0.0, 0.0, 12.0])
    cal = calibrate(raised, pixels, STAR_I, full=True, fallback=False)
    np.testing.assert_allclose(cal.world_to_pixel(raised), full.world_to_pixel(world),
                               atol=1e-6)


def test_calibration_file_round_trip(full, tmp_path):
    from wmr_opt.vision.model import Calibration

    path = tmp_path / "cal.toml"
    full.save(path)
    back = Calibration.load(path)
    np.testing.assert_array_equal(back.parameter_vector, full.parameter_vector)
    np.testing.assert_array_equal(back.diagnostics.covariance, full.diagnostics.covariance)
    assert back.diagnostics.parameter_names == full.diagnostics.parameter_names
    assert back.camera == full.camera


def test_non_coplanar_reference_data_is_refused(reference_data):
    data = np.loadtxt(reference_data / "calibration" / "tsai" / "ncc_cd.dat")
    assert data.shape == (300, 5)
    with pytest.raises(CalibrationError, match="not coplanar"):
        calibrate(data[:, :3], data[:, 3:], STAR_I)
