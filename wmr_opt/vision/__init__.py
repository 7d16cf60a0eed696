"""Camera calibration (Tsai's coplanar method) and robot localisation from an overhead camera.

``tsai`` calibrates (Stage 1 linear, Stage 2 as a CasADi NLP, full ML refinement),
``homography`` is the fallback for a target nearly parallel to the image, ``localize`` maps
pixels to the floor with the predicted uncertainty, ``detect`` finds chessboards and the
robot's ArUco marker (or its red front / blue rear colour blobs) with OpenCV.
"""

from wmr_opt.vision.detect import (
    BlobPose,
    HsvRange,
    RobotPose,
    detect_blob_pose,
    detect_robot_pose,
    find_chessboard,
)
from wmr_opt.vision.homography import HomographyCalibration
from wmr_opt.vision.localize import (
    floor_to_pixel,
    load_calibration,
    pixel_to_floor,
    position_std_mm,
    std_map,
)
from wmr_opt.vision.model import Calibration, Diagnostics, ErrorStats
from wmr_opt.vision.sensor import CameraConstants
from wmr_opt.vision.tsai import calibrate

__all__ = [
    "BlobPose",
    "Calibration",
    "CameraConstants",
    "Diagnostics",
    "ErrorStats",
    "HomographyCalibration",
    "HsvRange",
    "RobotPose",
    "calibrate",
    "detect_blob_pose",
    "detect_robot_pose",
    "find_chessboard",
    "floor_to_pixel",
    "load_calibration",
    "pixel_to_floor",
    "position_std_mm",
    "std_map",
]
