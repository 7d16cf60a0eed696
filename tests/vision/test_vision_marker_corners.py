"""The marker's true corners: the floor geometry the detector's corners are compared with."""

import math

import numpy as np
import pytest

from wmr_opt.vision.stage_scenes import marker_corners_mm


@pytest.mark.parametrize("heading", [0.0, 0.7, -2.5])
@pytest.mark.parametrize("up", [1.0, -1.0])
def test_corners_are_a_square_of_the_side_about_the_centre(heading, up):
    corners = marker_corners_mm(120.0, -40.0, heading, 50.0, up)
    assert corners.shape == (4, 2)
    np.testing.assert_allclose(corners.mean(axis=0), [120.0, -40.0], atol=1e-12)
    sides = np.linalg.norm(np.roll(corners, -1, axis=0) - corners, axis=1)
    np.testing.assert_allclose(sides, 50.0, rtol=1e-12)
    # corner 0 -> 1 runs along the heading (ArUco's top edge, left to right)
    edge = corners[1] - corners[0]
    np.testing.assert_allclose(edge / 50.0, [math.cos(heading), math.sin(heading)],
                               atol=1e-12)
    # the top edge lies on the marker's +y side for up = +1, on its -y side for up = -1
    normal = np.array([-math.sin(heading), math.cos(heading)])
    assert np.sign((corners[0] - corners.mean(axis=0)) @ normal) == up
