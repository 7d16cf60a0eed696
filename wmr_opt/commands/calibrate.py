"""``wmr-opt calibrate``: Tsai calibration from a point file or from chessboard images."""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path

import click
import numpy as np

from wmr_opt.commands.common import cli_errors, read_table, writable_dir, writable_file
from wmr_opt.errors import CalibrationError, ConfigError
from wmr_opt.vision.detect import find_chessboard, read_grey
from wmr_opt.vision.homography import HomographyCalibration
from wmr_opt.vision.model import Calibration
from wmr_opt.vision.sensor import CameraConstants
from wmr_opt.vision.tsai import calibrate as tsai_calibrate

logger = logging.getLogger(__name__)


def read_points(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Rows ``xw yw zw Xf Yf`` (mm, mm, mm, px, px; Willson's format)."""
    # A non-finite value is named here by the file's line (the calibration would name the
    # point by its 0-based index among the points).
    data = read_table(path, "xw yw zw Xf Yf", "points file")
    return data[:, :3], data[:, 3:]


def summary(calibration: Calibration | HomographyCalibration, world: np.ndarray,
            pixels: np.ndarray) -> dict:
    """The JSON summary of a calibration (keys as documented in the issue)."""
    dist, und = calibration.error_stats(world, pixels)
    d = calibration.diagnostics
    error = {name: {k: v for k, v in stats.as_dict().items() if k != "sse_px2"}
             for name, stats in (("distorted", dist), ("undistorted", und))}
    out: dict = {"method": d.method if d else None,
                 "f_mm": None, "kappa1_per_mm2": calibration.kappa1_per_mm2,
                 "kappa2_per_mm4": None, "T_mm": None, "R": None, "Rx_deg": None,
                 "Ry_deg": None, "Rz_deg": None, "Cx_px": calibration.Cx_px,
                 "Cy_px": calibration.Cy_px, "sx": calibration.sx, "error": error,
                 "n_points": int(len(world))}
    if isinstance(calibration, Calibration):
        rx, ry, rz = (math.degrees(a) for a in calibration.rpy_rad)
        out.update({"f_mm": calibration.f_mm, "kappa2_per_mm4": calibration.kappa2_per_mm4,
                    "T_mm": calibration.T_mm.tolist(), "R": calibration.R.tolist(),
                    "Rx_deg": rx, "Ry_deg": ry, "Rz_deg": rz})
    else:
        out["H"] = calibration.H.tolist()
    if d is not None:
        out["diagnostics"] = {
            "corr_f_Tz": None if math.isnan(d.corr_f_Tz) else d.corr_f_Tz,
            "condition_number": d.condition_number, "tilt_deg": d.tilt_deg,
            "degenerate": d.degenerate,
            "std": {name: d.std(name) for name in d.parameter_names},
            "n_inliers": int(np.count_nonzero(d.inliers))}
    out["warnings"] = list(d.warnings) if d else []
    return out


def _print_summary(s: dict) -> None:
    click.echo(f"method: {s['method']}   points: {s['n_points']}")
    if s["f_mm"] is not None:
        click.echo(f"f = {s['f_mm']:.6f} mm   kappa1 = {s['kappa1_per_mm2']:.6e} 1/mm^2")
        tx, ty, tz = s["T_mm"]
        click.echo(f"Tx = {tx:.6f}  Ty = {ty:.6f}  Tz = {tz:.6f} mm")
        click.echo(f"Rx = {s['Rx_deg']:.6f}  Ry = {s['Ry_deg']:.6f}  Rz = {s['Rz_deg']:.6f} deg")
        for row in s["R"]:
            click.echo("    " + "  ".join(f"{v:10.6f}" for v in row))
    else:
        click.echo(f"floor homography + kappa1 = {s['kappa1_per_mm2']:.6e} 1/mm^2")
    click.echo(f"Cx = {s['Cx_px']:.6f}  Cy = {s['Cy_px']:.6f} px")
    for name in ("distorted", "undistorted"):
        e = s["error"][name]
        click.echo(f"{name} image plane error: mean {e['mean_px']:.6f}  std {e['std_px']:.6f}"
                   f"  max {e['max_px']:.6f}  rms {e['rms_px']:.6f} px")
    for warning in s["warnings"]:
        click.echo(f"warning: {warning}")


@click.command("calibrate")
@click.option("--points", "points_file", type=click.Path(path_type=Path),
              help="Calibration points, rows 'xw yw zw Xf Yf' (mm, mm, mm, px, px).")
@click.option("--camera", "camera_file", type=click.Path(path_type=Path),
              help="CAMERA.toml: Ncx, Nfx, dx_mm, dy_mm, Cx_px, Cy_px, sx[, f_mm].")
@click.option("--images", "images_dir", type=click.Path(path_type=Path),
              help="Folder of chessboard images (calibrated one view at a time).")
@click.option("--pattern", default="9x6", show_default=True,
              help="Inner corners per row x per column.")
@click.option("--square-mm", type=float, default=25.0, show_default=True,
              help="Side of a chessboard square [mm].")
@click.option("--full", is_flag=True, help="Full maximum-likelihood refinement "
              "(R, T, f, kappa1, Cx, Cy); always on with --images.")
@click.option("--kappa2", is_flag=True, help="Also estimate a second radial term.")
@click.option("--fixed-centre", is_flag=True, help="With --full, hold Cx, Cy at the nominal "
              "centre.")
@click.option("--robust", type=click.Choice(["none", "huber", "3sigma"]), default="none",
              show_default=True, help="Huber re-weighting or 3-sigma point rejection.")
@click.option("--stage2-solver", type=click.Choice(["casadi", "willson"]), default="casadi",
              show_default=True, help="Nonlinear Stage 2 (f, Tz, kappa1): the CasADi NLP, or "
              "MINPACK lmdif with Willson's residuals and tolerances (reproduces his ccal).")
@click.option("--out", "out_file", type=click.Path(path_type=Path),
              help="Write the calibration (TOML) for 'wmr-opt localize'.")
@click.option("--report", "report_dir", type=click.Path(path_type=Path),
              help="Write the residual-vector figure, the std map and the Table 1 "
                   "comparison here.")
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON.")
def calibrate_command(points_file: Path | None, camera_file: Path | None,
                      images_dir: Path | None, pattern: str, square_mm: float, full: bool,
                      kappa2: bool, fixed_centre: bool, robust: str, stage2_solver: str,
                      out_file: Path | None, report_dir: Path | None, as_json: bool) -> None:
    """Calibrate the overhead camera by Tsai's coplanar method."""
    with cli_errors(as_json=as_json):
        if out_file is not None:
            writable_file(out_file, "--out")
        if report_dir is not None:
            writable_dir(report_dir, "--report")
        if (points_file is None) == (images_dir is None):
            raise ConfigError("give exactly one of --points FILE or --images DIR")
        if points_file is not None:
            if camera_file is None:
                raise ConfigError("--points needs --camera CAMERA.toml")
            camera = CameraConstants.from_toml(camera_file)
            world, pixels = read_points(points_file)
            cal = tsai_calibrate(world, pixels, camera, full=full, kappa2=kappa2,
                                 free_centre=not fixed_centre, robust=robust,  # type: ignore[arg-type]
                                 stage2_solver=stage2_solver)  # type: ignore[arg-type]
            result = summary(cal, world, pixels)
            if out_file is not None:
                cal.save(out_file)
                result["calibration_file"] = str(out_file)
            if report_dir is not None:
                result["report"] = _write_report(cal, world, pixels, report_dir)
            if as_json:
                click.echo(json.dumps(result, indent=2))
            else:
                _print_summary(result)
            return
        result = _calibrate_images(images_dir, pattern, square_mm, camera_file, kappa2,
                                   fixed_centre, robust)
        if as_json:
            click.echo(json.dumps(result, indent=2))
        else:
            for view in result["views"]:
                if view["found"]:
                    click.echo(f"{view['image']}: rms {view['error']['distorted']['rms_px']:.4f}"
                               f" px  f {view['f_px']:.2f} px  centre ({view['Cx_px']:.1f}, "
                               f"{view['Cy_px']:.1f})  tilt {view['tilt_deg']:.1f} deg")
                else:
                    click.echo(f"{view['image']}: chessboard not found")
            o = result["overall"]
            click.echo(f"views calibrated: {o['n_views']}   median per-view RMS "
                       f"{o['median_rms_px']:.4f} px   f median {o['median_f_px']:.2f} px")


def _parse_pattern(pattern: str) -> tuple[int, int]:
    try:
        cols, rows = (int(v) for v in pattern.lower().split("x"))
    except ValueError as err:
        raise ConfigError(f"--pattern: expected COLSxROWS such as 9x6, got {pattern!r}") from err
    if cols < 2 or rows < 2:
        raise ConfigError(f"--pattern: need at least 2x2 inner corners, got {pattern!r}")
    return cols, rows


def _calibrate_images(images_dir: Path, pattern: str, square_mm: float,
                      camera_file: Path | None, kappa2: bool, fixed_centre: bool,
                      robust: str) -> dict:
    """Detect the board in every image and calibrate each view on its own."""
    cols_rows = _parse_pattern(pattern)
    if not images_dir.is_dir():
        raise ConfigError(f"--images: {images_dir} is not a folder")
    paths = sorted(p for p in images_dir.iterdir()
                   if p.suffix.lower() in (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff"))
    if not paths:
        raise ConfigError(f"--images: no images in {images_dir}")
    views, rms, focal = [], [], []
    camera: CameraConstants | None = (CameraConstants.from_toml(camera_file)
                                      if camera_file is not None else None)
    for path in paths:
        image = read_grey(path)
        if camera is None:
            h, w = image.shape
            # the images do not fix the pixel pitch; 1 um makes f in mm = f in px / 1000
            camera = CameraConstants(w, w, 0.001, 0.001, w / 2.0, h / 2.0, 1.0,
                                     width_px=w, height_px=h)
        found = find_chessboard(image, cols_rows, square_mm)
        if found is None:
            views.append({"image": path.name, "found": False})
            continue
        world, pixels = found
        try:
            cal = tsai_calibrate(world, pixels, camera, full=True, kappa2=kappa2,
                                 free_centre=not fixed_centre, robust=robust,  # type: ignore[arg-type]
                                 fallback=False)
        except CalibrationError as err:
            views.append({"image": path.name, "found": True, "error_message": str(err)})
            continue
        s = summary(cal, world, pixels)
        s.update({"image": path.name, "found": True, "f_px": cal.f_mm / camera.dpx_mm,
                  "tilt_deg": cal.diagnostics.tilt_deg if cal.diagnostics else None})
        views.append(s)
        rms.append(s["error"]["distorted"]["rms_px"])
        focal.append(s["f_px"])
    if not rms:
        raise CalibrationError(f"no view in {images_dir} could be calibrated (pattern "
                               f"{pattern})")
    return {"views": views,
            "overall": {"n_images": len(paths), "n_views": len(rms),
                        "median_rms_px": float(np.median(rms)),
                        "mean_rms_px": float(np.mean(rms)),
                        "median_f_px": float(np.median(focal))}}


def _write_report(cal: Calibration | HomographyCalibration, world: np.ndarray,
                  pixels: np.ndarray, report_dir: Path) -> dict:
    """Residual figure, std map and Table 1 comparison in ``report_dir``."""
    from wmr_opt.vision.figures import residual_figure, std_map_figure, table1_markdown

    report_dir.mkdir(parents=True, exist_ok=True)
    cal.save(report_dir / "calibration.toml")
    residuals = residual_figure(cal, world, pixels, report_dir / "residuals.png")
    std = std_map_figure(cal, world, report_dir / "position_std.png")
    table = report_dir / "table1.md"
    tmp = table.with_name(table.name + ".tmp")
    tmp.write_text(table1_markdown(cal, world, pixels))
    tmp.replace(table)
    return {"residuals": str(residuals), "position_std": str(std), "table1": str(table),
            "calibration": str(report_dir / "calibration.toml")}
