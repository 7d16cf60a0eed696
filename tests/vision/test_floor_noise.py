"""The camera's floor noise map from the paper camera's calibration file.

``studies/cameras/paper_calibration.toml`` was made by ``wmr-opt calibrate`` from a rendered
view of the paper's camera (its header gives the commands); the camera it renders is
rebuilt here from the same constants (Table 1) to know its optical centre and axis.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from wmr_opt.vision.floor_noise import floor_noise_factors_mm, pixel_noise_covariance_mm2
from wmr_opt.vision.localize import floor_to_pixel, load_calibration, pixel_to_floor
from wmr_opt.vision.model import Calibration
from wmr_opt.vision.sensor import CameraConstants, rotation_from_rpy

PAPER_CALIBRATION = (Path(__file__).resolve().parents[2] / "studies" / "cameras"
                     / "paper_calibration.toml")
#: The true camera of the rendered view (Table 1): rotation world -> camera, and its
#: optical centre in the floor frame [mm].
TRUE_R = rotation_from_rpy(*np.radians([5.98, 8.73, -0.02]))
TRUE_CENTRE_MM = -TRUE_R.T @ np.array([1.49, 2.84, 429.38])
PIXEL_STD_PX = 0.5
IMAGE_PX = (320, 240)


def factors_at(points_mm: np.ndarray, pixel_std_px: float = PIXEL_STD_PX) -> np.ndarray:
    """Cholesky factors ``l11, l21, l22`` [mm] at each floor point (one 1 x 1 grid each)."""
    return np.array([floor_noise_factors_mm(PAPER_CALIBRATION, [x], [y], pixel_std_px)[0, 0]
                     for x, y in points_mm])


def per_coordinate_std_mm(f: np.ndarray) -> np.ndarray:
    """RMS over x and y of the standard deviation of each factor triple [mm]."""
    return np.sqrt(0.5 * (f[..., 0] ** 2 + f[..., 1] ** 2 + f[..., 2] ** 2))


def in_image(calibration: object, floor_mm: np.ndarray, margin_px: float = 2.0) -> np.ndarray:
    """Mask of the floor points whose image falls inside the frame."""
    px = floor_to_pixel(calibration, floor_mm)
    return ((px[:, 0] > margin_px) & (px[:, 0] < IMAGE_PX[0] - margin_px)
            & (px[:, 1] > margin_px) & (px[:, 1] < IMAGE_PX[1] - margin_px))


@pytest.fixture(scope="module")
def calibration() -> object:
    return load_calibration(PAPER_CALIBRATION)


def test_the_file_is_a_floor_calibration_of_the_paper_camera(calibration):
    camera = CameraConstants.from_toml(PAPER_CALIBRATION.parent / "paper_usb.toml")
    truth = Calibration(camera, TRUE_R, np.array([1.49, 2.84, 429.38]), 7.96, 0.003946, 0.0,
                        160.0, 120.0, 1.0)
    assert calibration.camera == camera
    assert calibration.kappa1_per_mm2 == pytest.approx(0.003946, rel=0.02)
    u, v = np.meshgrid(np.linspace(5.0, 315.0, 16), np.linspace(5.0, 235.0, 12))
    pixels = np.column_stack([u.ravel(), v.ravel()])
    error = np.hypot(*(pixel_to_floor(calibration, pixels) - pixel_to_floor(truth, pixels)).T)
    # [mm], about 0.8 mm of floor per pixel; measured 0.03 RMS, 0.15 at the corners the
    # board does not reach
    assert math.sqrt(np.mean(error ** 2)) < 0.05
    assert error.max() < 0.25


def depth_mm(floor_mm: np.ndarray) -> np.ndarray:
    """Depth of floor points along the true camera's optical axis [mm]."""
    world = np.column_stack([floor_mm, np.zeros(len(floor_mm))])
    return (world - TRUE_CENTRE_MM) @ TRUE_R[2]


def lens_share(calibration: object, pixels_px: np.ndarray) -> np.ndarray:
    """Floor noise at ``pixels_px`` with the plane's perspective divided out.

    The noise ellipse's area-equivalent standard deviation ``det(cov)^(1/4)`` [mm]: for a
    pinhole looking at a plane it is proportional to ``depth^1.5`` (the area a pixel covers
    grows as depth^3), so what is left after dividing it out is the lens's share.
    """
    floor = pixel_to_floor(calibration, pixels_px)
    cov = pixel_noise_covariance_mm2(calibration, floor, PIXEL_STD_PX)
    return np.linalg.det(cov) ** 0.25 / depth_mm(floor) ** 1.5


def test_noise_grows_away_from_the_image_centre(calibration):
    u, v = np.meshgrid(np.linspace(5.0, 315.0, 32), np.linspace(5.0, 235.0, 24))
    pixels = np.column_stack([u.ravel(), v.ravel()])
    radius = np.hypot(pixels[:, 0] - IMAGE_PX[0] / 2, pixels[:, 1] - IMAGE_PX[1] / 2)
    share = lens_share(calibration, pixels)
    rank_share, rank_radius = np.argsort(np.argsort(share)), np.argsort(np.argsort(radius))
    assert np.corrcoef(rank_share, rank_radius)[0, 1] > 0.99
    # barrel distortion (kappa1 > 0): a pixel at the corner covers about 6 % more floor
    assert 1.04 < share.max() / share.min() < 1.10
    # and along every ray from the image centre, strictly
    for angle in np.radians(np.arange(0.0, 360.0, 30.0)):
        r = np.arange(0.0, 200.0, 8.0)
        ray = np.array(IMAGE_PX) / 2 + r[:, None] * [math.cos(angle), math.sin(angle)]
        ray = ray[(ray[:, 0] > 2) & (ray[:, 0] < 318) & (ray[:, 1] > 2) & (ray[:, 1] < 238)]
        assert np.all(np.diff(lens_share(calibration, ray)) > 0)
    # the map itself (per coordinate, over the floor the camera sees): about 0.8 mm of
    # floor per pixel at 420 mm, so 0.4 mm at 0.5 px, larger where the floor is deeper
    xs, ys = np.linspace(-140.0, 130.0, 28), np.linspace(-105.0, 105.0, 22)
    grid = floor_noise_factors_mm(PAPER_CALIBRATION, xs, ys, PIXEL_STD_PX)
    gx, gy = np.meshgrid(xs, ys)
    floor = np.column_stack([gx.ravel(), gy.ravel()])
    inside = in_image(calibration, floor)
    assert inside.sum() > 300
    std = per_coordinate_std_mm(grid).ravel()[inside]
    assert 0.35 < std.min() < 0.41
    assert 0.45 < std.max() < 0.55
    rank_std = np.argsort(np.argsort(std))
    rank_depth = np.argsort(np.argsort(depth_mm(floor[inside])))
    assert np.corrcoef(rank_std, rank_depth)[0, 1] > 0.9


def test_noise_matches_a_monte_carlo_of_pixel_noise(calibration):
    rng = np.random.default_rng(20261216)
    centre_px = np.array([[IMAGE_PX[0] / 2, IMAGE_PX[1] / 2]])
    corners_px = np.array([[15.0, 15.0], [305.0, 15.0], [15.0, 225.0], [305.0, 225.0]])
    points = np.vstack([pixel_to_floor(calibration, np.vstack([centre_px, corners_px])),
                        TRUE_CENTRE_MM[None, :2]])
    factors = factors_at(points)
    n = 40000
    for point, (l11, l21, l22) in zip(points, factors, strict=True):
        pixel = floor_to_pixel(calibration, point[None, :])
        noisy = pixel + rng.normal(0.0, PIXEL_STD_PX, (n, 2))
        cov_mc = np.cov(pixel_to_floor(calibration, noisy).T)
        low = np.array([[l11, 0.0], [l21, l22]])
        cov = low @ low.T
        # standard deviations and correlation within a few % (sampling: about 0.4 %)
        np.testing.assert_allclose(np.sqrt(np.diag(cov_mc)), np.sqrt(np.diag(cov)),
                                   rtol=0.03)
        corr = cov[0, 1] / math.sqrt(cov[0, 0] * cov[1, 1])
        corr_mc = cov_mc[0, 1] / math.sqrt(cov_mc[0, 0] * cov_mc[1, 1])
        assert abs(corr_mc - corr) < 0.03
        np.testing.assert_allclose(np.linalg.eigvalsh(cov_mc), np.linalg.eigvalsh(cov),
                                   rtol=0.03)


def test_noise_scales_with_the_pixel_noise():
    points = np.array([[0.0, 0.0], [100.0, 80.0], [-120.0, -90.0]])
    np.testing.assert_allclose(factors_at(points, 1.0), 2.0 * factors_at(points, 0.5),
                               rtol=1e-12)
    assert np.all(factors_at(points, 0.0) == 0.0)
