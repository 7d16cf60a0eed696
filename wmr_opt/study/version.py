"""The code version that study point ids include: package version plus a source hash."""

from __future__ import annotations

import hashlib
from functools import cache
from pathlib import Path

from wmr_opt._version import __version__

#: The package's folder (not ``import wmr_opt``: the root re-exports the upper layers).
_PACKAGE_DIR = Path(__file__).parent.parent

#: Parts of the package that cannot change a study's results (drawing, printing).
#: The pipeline runs studies but computes none of their points: its own stages are keyed by
#: :func:`pipeline_version` as well.
_PRESENTATION = ("commands", "report", "pipeline", "cli.py", "__main__.py")


def result_sources() -> list[Path]:
    """Every source file whose content can change a result, in a stable order.

    That is the whole package (the config readers, model, control, planning, vision,
    simulator, study code...) except the presentation layers :data:`_PRESENTATION`.
    """
    root = _PACKAGE_DIR
    files = []
    for f in sorted(root.rglob("*")):
        rel = f.relative_to(root)
        if not f.is_file() or f.suffix not in (".py", ".c", ".h") or \
                "__pycache__" in rel.parts or rel.parts[0] in _PRESENTATION:
            continue
        files.append(f)
    return files


@cache
def code_version() -> str:
    """``"<version>+<12 hex digits>"``: the hash covers :func:`result_sources`."""
    root = _PACKAGE_DIR
    digest = hashlib.sha256()
    for f in result_sources():
        digest.update(f.relative_to(root).as_posix().encode())
        digest.update(f.read_bytes())
    return f"{__version__}+{digest.hexdigest()[:12]}"


@cache
def pipeline_version() -> str:
    """12 hex digits over the pipeline's sources (``wmr_opt/pipeline``): part of its stage keys."""
    root = _PACKAGE_DIR
    digest = hashlib.sha256()
    for f in sorted((root / "pipeline").rglob("*.py")):
        digest.update(f.relative_to(root).as_posix().encode())
        digest.update(f.read_bytes())
    return digest.hexdigest()[:12]
