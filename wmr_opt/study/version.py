"""The code version that study point ids include: package version plus a source hash."""

from __future__ import annotations

import hashlib
from functools import cache
from pathlib import Path

import wmr_opt

#: Sub-packages whose source decides simulation results.
_RESULT_PACKAGES = ("model", "control", "sim", "study")


@cache
def code_version() -> str:
    """``"<version>+<12 hex digits>"``: the hash covers the modules that compute results."""
    root = Path(wmr_opt.__file__).parent
    digest = hashlib.sha256()
    files = [root / "trajectory.py"]
    for pkg in _RESULT_PACKAGES:
        files.extend(sorted((root / pkg).glob("*.py")))
    for f in files:
        digest.update(f.relative_to(root).as_posix().encode())
        digest.update(f.read_bytes())
    return f"{wmr_opt.__version__}+{digest.hexdigest()[:12]}"
