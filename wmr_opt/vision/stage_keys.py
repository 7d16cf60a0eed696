"""The keys of the pipeline's ``vision`` stage (``[run.vision]``), declared once.

A module of its own with no import beyond :mod:`wmr_opt.config`, so the pipeline's stage
registry reads the declaration without loading the vision code (OpenCV, the calibration).
"""

from __future__ import annotations

from dataclasses import dataclass

from wmr_opt.config import REQUIRED, key

#: Calibration methods of the stage.
METHODS = ("full", "basic")


@dataclass(frozen=True)
class VisionStageKeys:
    """The keys of ``[run.vision]``, as declared (their defaults are the paper's Table 1).

    Attributes
    ----------
    camera, f_mm, kappa1_per_mm2, T_mm, R_deg : see their ``help``
        The true camera.
    pixel_noise_px, method, repeats, frames, marker_side_mm, marker_height_mm, seed : see
        their ``help``
        The calibration, its check and the localisation.
    """

    camera: str = key(REQUIRED, "string", unit="path of a camera constants file",
                      help="camera constants file (sensor, pixel pitch, image size) of the "
                           "camera that renders the views")
    f_mm: float = key(7.96, "number", unit="mm", minimum=0.0, exclusive=True,
                      help="focal length of the true camera (paper Table 1)")
    kappa1_per_mm2: float = key(0.003946, "number", unit="1/mm^2",
                                help="radial distortion of the true camera (paper Table 1)")
    T_mm: tuple[float, float, float] = key(
        (1.49, 2.84, 429.38), "vector", length=3, unit="mm",
        help="translation (Tx, Ty, Tz) of the true camera, camera = R floor + T (paper "
             "Table 1)")
    R_deg: tuple[float, float, float] = key(
        (5.98, 8.73, -0.02), "vector", length=3, unit="deg",
        help="rotation angles (Rx, Ry, Rz) of the true camera (paper Table 1)")
    pixel_noise_px: float = key(0.5, "number", unit="px", minimum=0.0,
                                help="std of the noise added to each coordinate of the "
                                     "detected corners of the calibration view")
    method: str = key("full", "string", choices=METHODS,
                      help='"full" (Tsai Stage 1 linear, Stage 2 for f, Tz, kappa1, then '
                           'maximum likelihood over R, T, f, kappa1) or "basic" (without the '
                           'last step, as the paper)')
    repeats: int = key(20, "integer", minimum=0, maximum=1000,
                       help="calibrations repeated with fresh pixel noise, by both methods, "
                            "to check the stated uncertainty (0: none)")
    frames: int = key(40, "integer", minimum=1, maximum=1000,
                      help="frames rendered along the nominal run to localise the robot")
    marker_side_mm: float = key(40.0, "number", unit="mm", minimum=0.0, exclusive=True,
                                help="side of the robot's ArUco marker")
    marker_height_mm: float = key(0.0, "number", unit="mm", minimum=0.0,
                                  help="height of the marker above the floor")
    seed: int = key(1, "integer", minimum=0, help="seed of the pixel and grey-level noise")
