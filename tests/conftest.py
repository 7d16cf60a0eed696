"""Shared test fixtures: the location of the vendored reference data in ``tests/data``."""

from __future__ import annotations

from pathlib import Path

import pytest

REFERENCE_DATA = Path(__file__).resolve().parent / "data"
REQUIRED = (
    "calibration/tsai/cc_cd.dat",
    "calibration/tsai/ncc_cd.dat",
    "calibration/opencv_left/left01.jpg",
)


@pytest.fixture(scope="session")
def reference_data() -> Path:
    """Path of ``tests/data`` (see its README); fails loudly where a reference file is missing."""
    missing = [name for name in REQUIRED if not (REFERENCE_DATA / name).is_file()]
    if missing:
        raise FileNotFoundError(
            f"reference data missing under {REFERENCE_DATA}: {', '.join(missing)} "
            "(the files are part of the repository; restore them from git)")
    return REFERENCE_DATA
