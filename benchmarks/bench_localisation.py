"""Floor-localisation accuracy on synthetic overhead scenes, against OpenCV.

For the paper's camera at tilts 2, 10 and 30 deg: calibrate from a noisy floor grid
(0.15 px), then localise a denser test grid, both from noise-free pixels (the error the
calibration itself causes) and from pixels observed with the same noise (what the robot's
localisation sees). Prints median, p95, max and p95 / median of the per-trial RMS floor
error [mm], for ours and for OpenCV's calibrateCamera (single view, centre fixed, k1 only),
with a bootstrap 90 % interval of p95 / median, and the p95 / median that the first-order
error modes of our calibration covariance predict (what a maximum-likelihood fit scatters
like: a ratio inside the interval is statistics, not trials gone astray). OpenCV's model
(forward polynomial distortion) does not contain the true Tsai camera: its bias raises the
median and so lowers its ratio. Then the ArUco and the two-blob pose errors on rendered
frames.

    python benchmarks/bench_localisation.py [--trials 200] [--frames 20]
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from wmr_opt.vision.detect import detect_blob_pose, detect_robot_pose
from wmr_opt.vision.localize import pixel_to_floor, rms_error_quantiles_mm
from wmr_opt.vision.synthetic import (
    PAPER_CAMERA,
    opencv_floor_positions,
    overhead_camera,
    render_blob_frame,
    render_marker_frame,
    rms_floor_error_mm,
    visible_grid,
)
from wmr_opt.vision.tsai import calibrate

NOISE_PX = 0.15


def line(name, e):
    e = np.asarray(e)
    med, p95 = np.median(e), np.percentile(e, 95)
    rng = np.random.default_rng(0)
    boot = [np.percentile(s, 95) / np.median(s)
            for s in (rng.choice(e, e.size) for _ in range(1000))]
    lo, hi = np.percentile(boot, [5, 95])
    return (f"    {name:28s} median {med:.4f}  p95 {p95:.4f}  max {e.max():.4f} mm  "
            f"p95/median {p95 / med:.3f} [{lo:.3f}, {hi:.3f}]")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--trials", type=int, default=200)
    parser.add_argument("--frames", type=int, default=20)
    args = parser.parse_args()
    for tilt in (2.0, 10.0, 30.0):
        truth = overhead_camera(tilt)
        world = visible_grid(truth, 20.0)
        test = visible_grid(truth, 7.0)
        test_px = truth.world_to_pixel(test)
        rng = np.random.default_rng(int(tilt * 100))
        res = {k: [] for k in ("ours", "opencv", "ours_obs", "opencv_obs")}
        model = ""
        for _ in range(args.trials):
            pixels = truth.world_to_pixel(world) + rng.normal(0, NOISE_PX, (len(world), 2))
            observed = test_px + rng.normal(0, NOISE_PX, test_px.shape)
            cal = calibrate(world, pixels, PAPER_CAMERA, full=True, free_centre=False)
            model = type(cal).__name__
            res["ours"].append(rms_floor_error_mm(pixel_to_floor(cal, test_px), test))
            res["ours_obs"].append(rms_floor_error_mm(pixel_to_floor(cal, observed), test))
            rival = opencv_floor_positions
            res["opencv"].append(rms_floor_error_mm(rival(world, pixels, test_px), test))
            res["opencv_obs"].append(rms_floor_error_mm(rival(world, pixels, observed), test))
        print(f"tilt {tilt:4.1f} deg, {len(world)} calibration points, {len(test)} test "
              f"points, {args.trials} trials, model {model}")
        print(line("ours, noise-free test px", res["ours"]))
        median, p95 = rms_error_quantiles_mm(cal, test_px)
        print(f"    {'predicted (covariance modes)':28s} median {median:.4f}  p95 {p95:.4f}"
              f"             p95/median {p95 / median:.3f}")
        print(line("OpenCV, noise-free test px", res["opencv"]))
        print(line("ours, observed test px", res["ours_obs"]))
        print(line("OpenCV, observed test px", res["opencv_obs"]))
        pos, head = [], []
        height = 25.0 if tilt >= 15 else 0.0
        cal = calibrate(world, truth.world_to_pixel(world)
                        + rng.normal(0, NOISE_PX, (len(world), 2)), PAPER_CAMERA, full=True,
                        free_centre=False)
        for k in range(args.frames):
            x, y = rng.uniform(85, 155), rng.uniform(65, 115)
            heading = rng.uniform(-math.pi, math.pi)
            frame = render_marker_frame(truth, x, y, heading, height_mm=height,
                                        blur_sigma_px=0.8, noise_std=3.0, seed=k)
            pose = detect_robot_pose(frame, cal, 0, height)
            pos.append(math.hypot(pose.x_mm - x, pose.y_mm - y))
            head.append(abs(math.degrees((pose.heading_rad - heading + math.pi)
                                         % (2 * math.pi) - math.pi)))
        print(f"    ArUco pose, {args.frames} frames, marker 60 mm at {height:g} mm: position "
              f"median {np.median(pos):.3f} max {np.max(pos):.3f} mm; heading median "
              f"{np.median(head):.3f} max {np.max(head):.3f} deg")
        pos, head = [], []
        for k in range(args.frames):
            x, y = rng.uniform(85, 155), rng.uniform(65, 115)
            heading = rng.uniform(-math.pi, math.pi)
            frame = render_blob_frame(truth, x, y, heading, height_mm=height,
                                      blur_sigma_px=0.8, noise_std=3.0, seed=k)
            pose = detect_blob_pose(frame, cal, height_mm=height)
            pos.append(math.hypot(pose.x_mm - x, pose.y_mm - y))
            head.append(abs(math.degrees((pose.heading_rad - heading + math.pi)
                                         % (2 * math.pi) - math.pi)))
        print(f"    blob pose, {args.frames} frames, discs 10 mm 50 mm apart at {height:g} mm: "
              f"position median {np.median(pos):.3f} max {np.max(pos):.3f} mm; heading median "
              f"{np.median(head):.3f} max {np.max(head):.3f} deg")


if __name__ == "__main__":
    main()
