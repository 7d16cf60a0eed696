"""Speed of the calibration and localisation, against OpenCV's calibrateCamera.

Prints: Stage 1 for 500 points; the CasADi problems' build time; the Stage-2 NLP and the
full ML refinement (<= 200 points) once built; OpenCV's calibrateCamera on the same single
view in the same run, and the ratio; pixel -> floor throughput. Run with ``nice``; the
numbers are medians of repeated calls.

    python benchmarks/bench_calibration.py [--repeats 50]
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np

from wmr_opt.vision import nlp
from wmr_opt.vision.localize import pixel_to_floor
from wmr_opt.vision.model import Calibration
from wmr_opt.vision.sensor import pixel_to_sensor
from wmr_opt.vision.synthetic import PAPER_CAMERA, overhead_camera
from wmr_opt.vision.tsai import calibrate, refine_full, stage1


def scene(n_points: int, tilt_deg: float = 30.0, seed: int = 0):
    """``n_points`` random floor points inside the frame and their noisy pixels."""
    truth = overhead_camera(tilt_deg)
    rng = np.random.default_rng(seed)
    px = np.column_stack([rng.uniform(10, 310, n_points), rng.uniform(10, 230, n_points)])
    floor = pixel_to_floor(truth, px)
    world = np.column_stack([floor, np.zeros(n_points)])
    pixels = truth.world_to_pixel(world) + rng.normal(0, 0.15, (n_points, 2))
    return truth, world, pixels


def median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def opencv_single_view(world, pixels, free_centre: bool):
    K0 = np.array([[530.0, 0, 160.0], [0, 530.0, 120.0], [0, 0, 1]])
    flags = (cv2.CALIB_USE_INTRINSIC_GUESS | cv2.CALIB_FIX_ASPECT_RATIO
             | cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3)
    if not free_centre:
        flags |= cv2.CALIB_FIX_PRINCIPAL_POINT
    return cv2.calibrateCamera([world.astype(np.float32)],
                               [pixels.astype(np.float32).reshape(-1, 1, 2)], (320, 240),
                               K0, None, flags=flags)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=50)
    args = parser.parse_args()
    r = args.repeats

    _, world, pixels = scene(500)
    sensor = pixel_to_sensor(pixels, PAPER_CAMERA, PAPER_CAMERA.Cx_px, PAPER_CAMERA.Cy_px, 1)
    t_stage1 = median_time(lambda: stage1(world, sensor), r)
    print(f"Stage 1, 500 points:                         {t_stage1 * 1e3:8.3f} ms "
          "(target <= 1 ms)")

    for n in (54, 100, 200):
        truth, world, pixels = scene(n, seed=n)
        t0 = time.perf_counter()
        nlp.basic_solver(n)
        nlp.full_solver(n)
        nlp.residual_jacobian(n)
        nlp.residual_jacobian_at(n)
        build = time.perf_counter() - t0
        basic = calibrate(world, pixels, PAPER_CAMERA, fallback=False)
        x0 = basic.parameter_vector
        free = np.ones(11, bool)
        free[8] = False  # kappa2 held at 0; Cx, Cy free (Willson's ccal_fo)
        t_full = median_time(lambda w=world, p=pixels, x=x0, f=free:
                             refine_full(w, p, PAPER_CAMERA, x, f), r)
        t_ipopt = median_time(lambda w=world, p=pixels, x=x0, f=free:
                              refine_full(w, p, PAPER_CAMERA, x, f, solver="ipopt"), r)
        x = refine_full(world, pixels, PAPER_CAMERA, x0, free)
        ours = Calibration.from_parameter_vector(PAPER_CAMERA, x)
        rms_ours = ours.error_stats(world, pixels)[0].rms_px
        t_basic_total = median_time(
            lambda w=world, p=pixels: calibrate(w, p, PAPER_CAMERA, fallback=False), r)
        t_full_total = median_time(
            lambda w=world, p=pixels: calibrate(w, p, PAPER_CAMERA, full=True,
                                                fallback=False), r)
        t_cv = median_time(lambda w=world, p=pixels: opencv_single_view(w, p, True), r)
        rms_cv = opencv_single_view(world, pixels, True)[0]
        print(f"{n:3d} points: NLP build (Stage 2 + full + Jacobian) {build * 1e3:8.1f} ms")
        print(f"            full ML refinement (built), LM    {t_full * 1e3:8.3f} ms "
              "(target <= 5 ms)")
        print(f"            full ML refinement, IPOPT NLP     {t_ipopt * 1e3:8.3f} ms")
        print(f"            calibrate() basic, end to end     {t_basic_total * 1e3:8.3f} ms")
        print(f"            calibrate(full=True), end to end  {t_full_total * 1e3:8.3f} ms")
        print(f"            cv2.calibrateCamera, same view    {t_cv * 1e3:8.3f} ms   "
              f"ratio ours(refinement)/OpenCV = {t_full / t_cv:5.2f}, "
              f"ours(end to end)/OpenCV = {t_full_total / t_cv:5.2f}")
        print(f"            RMS ours {rms_ours:.5f} px, OpenCV {rms_cv:.5f} px")

    truth = overhead_camera(30.0)
    rng = np.random.default_rng(1)
    px = np.column_stack([rng.uniform(0, 320, 1_000_000), rng.uniform(0, 240, 1_000_000)])
    t_loc = median_time(lambda: pixel_to_floor(truth, px, 25.0), max(3, r // 10))
    print(f"pixel -> floor, 1e6 points:                  {t_loc * 1e3:8.1f} ms = "
          f"{1e6 / t_loc / 1e6:6.2f} Mpoints/s (target >= 1)")


if __name__ == "__main__":
    main()
