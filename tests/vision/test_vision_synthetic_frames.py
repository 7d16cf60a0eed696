"""The shared steps of the synthetic frame renderers (vision.synthetic)."""

from __future__ import annotations

import numpy as np

from wmr_opt.vision.localize import pixel_to_floor
from wmr_opt.vision.synthetic import (
    finish_frame,
    overhead_camera,
    render_blob_frame,
    render_marker_frame,
    supersampled_floor,
)


def test_supersampled_floor_order_and_sub_pixel_centres():
    truth = overhead_camera(30.0)
    width, height = 6, 4
    one = supersampled_floor(truth, (width, height), 1, 0.0)
    u, v = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    np.testing.assert_allclose(one, pixel_to_floor(truth, np.column_stack([u.ravel(),
                                                                             v.ravel()])))
    two = supersampled_floor(truth, (width, height), 2, 15.0).reshape(height, width, 4, 2)
    # the 4 samples of pixel (u=2, v=1) sit at (2 -+ 0.25, 1 -+ 0.25), rows of samples in v
    expected = pixel_to_floor(truth, np.array([[1.75, 0.75], [2.25, 0.75], [1.75, 1.25],
                                               [2.25, 1.25]]), 15.0)
    np.testing.assert_allclose(two[1, 2], expected)


def test_finish_frame_averages_samples_and_quantises():
    width, height, ss = 3, 2, 2
    value = np.zeros(height * width * ss * ss)
    value[: ss * ss] = [0.0, 100.0, 200.0, 100.0]  # pixel (0, 0): mean 100
    value[ss * ss: 2 * ss * ss] = 300.0  # pixel (1, 0): clipped to 255
    img = finish_frame(value, (width, height), ss, 0.0, 0.0, 0)
    assert img.dtype == np.uint8 and img.shape == (height, width)
    assert img[0, 0] == 100 and img[0, 1] == 255 and img[1, 2] == 0
    colour = finish_frame(np.full((height * width * ss * ss, 3), [10.0, 20.0, 30.0]),
                          (width, height), ss, 0.0, 0.0, 0)
    assert colour.shape == (height, width, 3)
    np.testing.assert_array_equal(colour[1, 1], [10, 20, 30])


def test_finish_frame_noise_is_seeded():
    value = np.full(8 * 6 * 4, 128.0)
    a = finish_frame(value, (8, 6), 2, 0.7, 3.0, 1)
    assert np.array_equal(a, finish_frame(value, (8, 6), 2, 0.7, 3.0, 1))
    assert not np.array_equal(a, finish_frame(value, (8, 6), 2, 0.7, 3.0, 2))


def test_renderers_draw_the_target_where_the_camera_sees_it():
    truth = overhead_camera(30.0)
    marker = render_marker_frame(truth, 120.0, 90.0, 0.6, noise_std=0.0)
    assert marker.shape == (240, 320) and marker.min() < 40 and marker.max() > 215
    blobs = render_blob_frame(truth, 120.0, 90.0, 0.6, noise_std=0.0)
    assert blobs.shape == (240, 320, 3)
    centre = np.rint(truth.world_to_pixel(np.array([[120.0, 90.0, 0.0]]))[0]).astype(int)
    # the plate between the discs is dark grey (45), the floor far away mid grey (128)
    np.testing.assert_array_equal(blobs[centre[1], centre[0]], [45, 45, 45])
    np.testing.assert_array_equal(blobs[2, 2], [128, 128, 128])
