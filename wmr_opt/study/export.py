"""Export a study store: one row per (point, sample), as CSV, JSON or Parquet."""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Any

from wmr_opt.errors import StudyError
from wmr_opt.sim.metrics import METRIC_NAMES
from wmr_opt.study.store import StudyStore

FORMATS = ("csv", "json", "parquet")


def rows(store: StudyStore) -> list[dict[str, Any]]:
    """Flat rows: point id, stage, status, parameters (JSON), sample index, metrics.

    A sweep point's scenario condition is given by its ``conditions`` (axis -> setting);
    the scenario tables it replaces are left out of the rows (they are in the store).
    """
    out = []
    for rec in store.points():
        params = {k: v for k, v in rec.params.items() if k != "scenario"}
        base = {"point_id": rec.id, "stage": rec.stage, "seq": rec.seq,
                "status": rec.status, "params": json.dumps(params, sort_keys=True)}
        metrics = (rec.result or {}).get("metrics")
        if not metrics:
            out.append({**base, "sample": None, **{m: None for m in METRIC_NAMES},
                        "error": (rec.error or "").splitlines()[0] if rec.error else None})
            continue
        n = len(metrics["diverged"])
        for i in range(n):
            row = {**base, "sample": i}
            for m in METRIC_NAMES:
                v = metrics[m][i]
                row[m] = v if isinstance(v, bool) or (v is not None and math.isfinite(v)) \
                    else None
            row["error"] = None
            out.append(row)
    return out


def export(store: StudyStore, fmt: str, path: str | Path | None = None) -> str | None:
    """Write the rows in ``fmt`` to ``path`` (or return the text for csv/json)."""
    if fmt not in FORMATS:
        raise StudyError(f"--format: expected one of {FORMATS}, got {fmt!r}")
    data = rows(store)
    if fmt == "parquet":
        if path is None:
            raise StudyError("--format parquet needs --output FILE")
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            raise StudyError("--format parquet needs pyarrow: pip install 'wmr-opt[parquet]'"
                             ) from None
        pq.write_table(pa.Table.from_pylist(data), str(path))
        return None
    if fmt == "json":
        text = json.dumps({"meta": {k: v for k, v in store.meta().items() if k != "spec"},
                           "spec": store.spec(), "rows": data})
    else:
        buf = io.StringIO()
        cols = ["point_id", "stage", "seq", "status", "params", "sample", *METRIC_NAMES,
                "error"]
        w = csv.DictWriter(buf, fieldnames=cols)
        w.writeheader()
        w.writerows(data)
        text = buf.getvalue()
    if path is not None:
        Path(path).write_text(text)
        return None
    return text
