"""``wmr-opt localize``: floor coordinates of pixels, or the robot's pose in a frame."""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path

import click
import numpy as np

from wmr_opt.commands.common import cli_errors, read_table
from wmr_opt.errors import ConfigError
from wmr_opt.vision.detect import detect_blob_pose, detect_robot_pose, read_colour, read_grey
from wmr_opt.vision.localize import load_calibration, pixel_to_floor, position_std_mm

logger = logging.getLogger(__name__)


def read_pixels(path: Path) -> np.ndarray:
    """Rows ``Xf Yf`` [px]."""
    data = read_table(path, "Xf Yf", "pixels file")
    return data


@click.command("localize")
@click.option("--calibration", "calibration_file", required=True,
              type=click.Path(path_type=Path), help="CAL.toml from 'wmr-opt calibrate --out'.")
@click.option("--pixels", "pixels_file", type=click.Path(path_type=Path),
              help="Image points, rows 'Xf Yf' [px].")
@click.option("--image", "image_file", type=click.Path(path_type=Path),
              help="A camera frame with the robot's ArUco marker.")
@click.option("--height-mm", type=float, default=0.0, show_default=True,
              help="Height of the points (marker) above the floor [mm].")
@click.option("--marker-id", type=int, default=0, show_default=True,
              help="ArUco id (DICT_4X4_50) of the robot's marker.")
@click.option("--blobs", is_flag=True, help="With --image: find the robot by its two colour "
              "blobs (red front, blue rear) instead of the ArUco marker.")
@click.option("--pixel-std-px", type=float, default=0.0, show_default=True,
              help="Detection noise added to the predicted std [px].")
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON.")
def localize_command(calibration_file: Path, pixels_file: Path | None,
                     image_file: Path | None, height_mm: float, marker_id: int,
                     blobs: bool, pixel_std_px: float, as_json: bool) -> None:
    """Floor coordinates [mm] of image points, or the robot's pose, with predicted std."""
    with cli_errors(as_json=as_json):
        if (pixels_file is None) == (image_file is None):
            raise ConfigError("give exactly one of --pixels FILE or --image FILE")
        cal = load_calibration(calibration_file)
        with_std = cal.diagnostics is not None
        if pixels_file is not None:
            pixels = read_pixels(pixels_file)
            floor = pixel_to_floor(cal, pixels, height_mm)
            std = (position_std_mm(cal, pixels, height_mm, pixel_std_px) if with_std
                   else np.full(len(pixels), np.nan))
            rows = [{"x_px": float(p[0]), "y_px": float(p[1]), "x_mm": float(f[0]),
                     "y_mm": float(f[1]), "std_mm": None if math.isnan(s) else float(s)}
                    for p, f, s in zip(pixels, floor, std, strict=True)]
            if as_json:
                click.echo(json.dumps({"height_mm": height_mm, "points": rows}, indent=2))
            else:
                for r in rows:
                    std_text = "" if r["std_mm"] is None else f"  +- {r['std_mm']:.4f} mm"
                    click.echo(f"({r['x_px']:.3f}, {r['y_px']:.3f}) px -> ({r['x_mm']:.4f}, "
                               f"{r['y_mm']:.4f}) mm{std_text}")
            return
        if blobs:
            blob = detect_blob_pose(read_colour(image_file), cal, height_mm=height_mm)
            mid_px = 0.5 * (blob.front_px + blob.rear_px)[None, :]
            std = (float(position_std_mm(cal, mid_px, height_mm, pixel_std_px)[0])
                   if with_std else None)
            result = {"height_mm": height_mm, "detector": "blobs", "x_mm": blob.x_mm,
                      "y_mm": blob.y_mm, "heading_deg": math.degrees(blob.heading_rad),
                      "std_mm": std, "front_mm": blob.front_mm.tolist(),
                      "rear_mm": blob.rear_mm.tolist(), "front_px": blob.front_px.tolist(),
                      "rear_px": blob.rear_px.tolist()}
            if as_json:
                click.echo(json.dumps(result, indent=2))
            else:
                std_text = "" if std is None else f"  +- {std:.4f} mm"
                click.echo(f"robot at ({blob.x_mm:.3f}, {blob.y_mm:.3f}) mm{std_text}, "
                           f"heading {math.degrees(blob.heading_rad):.3f} deg (blobs)")
            return
        pose = detect_robot_pose(read_grey(image_file), cal, marker_id, height_mm)
        centre_px = pose.corners_px.mean(axis=0, keepdims=True)
        std = (float(position_std_mm(cal, centre_px, height_mm, pixel_std_px)[0])
               if with_std else None)
        result = {"height_mm": height_mm, "marker_id": marker_id, "x_mm": pose.x_mm,
                  "y_mm": pose.y_mm, "heading_deg": math.degrees(pose.heading_rad),
                  "std_mm": std, "corners_px": pose.corners_px.tolist()}
        if as_json:
            click.echo(json.dumps(result, indent=2))
        else:
            std_text = "" if std is None else f"  +- {std:.4f} mm"
            click.echo(f"robot at ({pose.x_mm:.3f}, {pose.y_mm:.3f}) mm{std_text}, heading "
                       f"{math.degrees(pose.heading_rad):.3f} deg")
