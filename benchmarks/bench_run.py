"""Time the whole job: ``wmr-opt run studies/paper.toml`` (issue 13: at most 5 minutes on
the project's 2-core machine), each stage, and the second run that computes nothing.

Every run is a fresh process into a fresh folder (``--fresh``). ``--cold`` also gives it an
empty kernel cache (``WMR_OPT_CACHE``), as on a fresh clone: the C kernels are compiled.

    python benchmarks/bench_run.py                  # default and smoke scale
    python benchmarks/bench_run.py --scale default  # one scale
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _run(scale: str, out: Path, fresh: bool, cache: str | None = None) -> float:
    """Wall time [s] of one ``wmr-opt run`` in a child process."""
    cmd = [sys.executable, "-m", "wmr_opt", "run", str(ROOT / "studies" / "paper.toml"),
           "--out", str(out), "--scale", scale, "--quiet"] + (["--fresh"] if fresh else [])
    t0 = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT,
                          env=dict(os.environ, PYTHONPATH=str(ROOT),
                                   **({"WMR_OPT_CACHE": cache} if cache else {})))
    wall = time.perf_counter() - t0
    if done.returncode not in (0, 4, 5):  # 4, 5: finished, a check failed (the verdict)
        raise RuntimeError(done.stdout[-2000:] + done.stderr[-2000:])
    return wall


def main() -> None:
    """Print the wall time of each scale, its stages, and the cached re-run."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scale", choices=["smoke", "default", "full"], action="append")
    ap.add_argument("--cold", action="store_true", help="start with no compiled kernel")
    args = ap.parse_args()
    scales = args.scale or ["default", "smoke"]
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    for scale in scales:
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / scale
            wall = _run(scale, out, fresh=True, cache=str(Path(tmp) / "kernels")
                        if args.cold else None)
            run = json.loads((out / "run.json").read_text())
            stages = ", ".join(f"{k} {v['seconds']:.1f}" for k, v in run["stages"].items())
            again = _run(scale, out, fresh=False)
            label = f"{scale}{' cold' if args.cold else ''}"
            print(f"{label:>12}: {wall:6.1f} s wall ({wall / 60:.2f} min; target "
                  f"{'2' if scale == 'smoke' else '5'} min)  stages [s]: {stages}")
            print(f"{'':>12}  re-run with nothing to compute: {again:.1f} s", flush=True)


if __name__ == "__main__":
    main()
