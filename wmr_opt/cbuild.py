"""Compiling generated C into cached shared objects, for every kernel of the package.

The simulator's kernels (:mod:`wmr_opt.sim.kernel`) and the visibility kernel
(:mod:`wmr_opt.planning.visibility_kernel`) are C sources built at run time. This module
finds the compiler, keeps the cache (``$WMR_OPT_CACHE`` or ``~/.cache/wmr_opt``), keys each
shared object by its source, flags, compiler and CPU (``-march=native`` code is only valid
on the CPU it was built for), and builds atomically: a crash never leaves a truncated
library behind, and concurrent builders of the same source each write a complete one.
"""

from __future__ import annotations

import hashlib
import logging
import os
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from pathlib import Path

logger = logging.getLogger(__name__)


def cache_dir() -> Path:
    """Folder of compiled kernels: ``$WMR_OPT_CACHE`` or ``~/.cache/wmr_opt`` (created)."""
    root = os.environ.get("WMR_OPT_CACHE")
    path = Path(root) if root else Path.home() / ".cache" / "wmr_opt"
    path.mkdir(parents=True, exist_ok=True)
    return path


def find_compiler() -> str | None:
    """The C compiler to use (``$CC``, else ``cc``/``gcc``), or None when there is none."""
    for name in (os.environ.get("CC"), "cc", "gcc"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


def cpu_signature() -> str:
    """The CPU's model name and feature flags (what ``-march=native`` compiles for)."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        import platform

        return platform.machine() + platform.processor()
    keep = [ln for ln in text.splitlines() if ln.startswith(("model name", "flags"))][:2]
    return "\n".join(keep)


def build_shared(source: str, stem: str, cflags: Sequence[str], ldflags: Sequence[str],
                 what: str) -> Path | None:
    """Compile ``source`` into ``<cache>/<stem>_<key>.so`` unless it is there already.

    Parameters
    ----------
    source : str
        The C source.
    stem : str
        Start of the file name.
    cflags, ldflags : sequence of str
        Compile flags (``-c``) and link flags (linked separately, so that e.g.
        ``-ffast-math`` at compile time does not pull in ``crtfastmath.o``).
    what : str
        What the kernel is, for the log ("the simulation kernel").

    Returns
    -------
    pathlib.Path or None
        The shared object, or None when no compiler exists or the build failed (logged).
    """
    compiler = find_compiler()
    if compiler is None:
        logger.warning("no C compiler found for %s", what)
        return None
    key = hashlib.sha256((source + " ".join((*cflags, *ldflags)) + compiler
                          + cpu_signature()).encode()).hexdigest()[:16]
    target = cache_dir() / f"{stem}_{key}.so"
    if target.exists():
        return target
    with tempfile.TemporaryDirectory(dir=cache_dir()) as tmp:
        src, obj, lib = Path(tmp) / "kernel.c", Path(tmp) / "kernel.o", Path(tmp) / "kernel.so"
        src.write_text(source)
        for cmd in ([compiler, *cflags, "-c", str(src), "-o", str(obj)],
                    [compiler, *ldflags, str(obj), "-o", str(lib), "-lm"]):
            logger.info("building %s: %s", what, " ".join(cmd))
            done = subprocess.run(cmd, capture_output=True, text=True)
            if done.returncode != 0:
                logger.warning("%s: build failed (%s)", what, done.stderr.strip()[:500])
                return None
        os.replace(lib, target)  # atomic: a crash never leaves a truncated .so
    return target
