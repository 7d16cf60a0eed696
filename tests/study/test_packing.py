"""Long lists of numbers in stored results are packed as binary and come back bit for bit."""

from __future__ import annotations

import json
import math
import sqlite3

import numpy as np

from wmr_opt.study.packing import MIN_PACKED, pack, unpack
from wmr_opt.study.store import StudyStore


def _same(a, b) -> bool:
    """Equal in type and value, floats bit for bit (NaN, signed zeros)."""
    if type(a) is not type(b):
        return False
    if isinstance(a, float):
        return np.float64(a).tobytes() == np.float64(b).tobytes()
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return a == b


def _result(n: int = 64) -> dict:
    rng = np.random.default_rng(2)
    values = rng.standard_normal(n).tolist()
    values[:6] = [math.nan, math.inf, -math.inf, -0.0, 5e-324, 1.7976931348623157e308]
    return {"metrics": {"max_error_m": values, "diverged": [bool(x) for x in rng.random(n) > .5],
                        "counts": list(range(n)),  # integers: left as JSON
                        "mixed": [1.0, None] * (n // 2)},
            "samples": {"params": rng.random((n, 5)).tolist(), "ragged": [[1.0], [2.0, 3.0]]},
            "summary": {"samples": n, "worst": {"max_error_m": 0.004}},
            "short": [0.5] * (MIN_PACKED - 1), "empty": [], "table_short": [[1.0, 2.0]]}


def test_packing_round_trips_bit_for_bit_and_packs_only_long_uniform_lists():
    result = _result()
    packed = pack(result)
    text = json.dumps(packed, allow_nan=True)
    assert _same(unpack(json.loads(text)), result)
    assert set(packed["metrics"]["max_error_m"]) == {"$f64"}
    assert set(packed["metrics"]["diverged"]) == {"$bool"}
    assert packed["samples"]["params"]["$cols"] == 5
    for kept in (("metrics", "counts"), ("metrics", "mixed"), ("samples", "ragged")):
        assert packed[kept[0]][kept[1]] == result[kept[0]][kept[1]]
    assert packed["short"] == result["short"] and packed["table_short"] == [[1.0, 2.0]]
    assert len(text) < len(json.dumps(result, allow_nan=True))
    assert result["metrics"]["max_error_m"][0] != result["metrics"]["max_error_m"][0]  # NaN
    # pack does not touch its argument
    assert isinstance(result["metrics"]["max_error_m"], list)


def test_the_store_packs_results_and_reads_results_stored_before_packing(tmp_path):
    result = _result(300)
    with StudyStore(tmp_path, spec_hash="h", spec={}) as st:
        st.register("mc", [("a", {}), ("b", {})])
        st.commit_result("a", result, 1.0)
    db = sqlite3.connect(tmp_path / "store.sqlite")
    text = db.execute("SELECT result FROM points WHERE id = 'a'").fetchone()[0]
    assert '"$f64"' in text and len(text) < len(json.dumps(result, allow_nan=True))
    # a result as stored before packing (plain JSON lists) reads unchanged
    db.execute("UPDATE points SET status='done', result=? WHERE id = 'b'",
               (json.dumps(result, allow_nan=True),))
    db.commit()
    db.close()
    with StudyStore(tmp_path) as st:
        got = {r.id: r.result for r in st.points()}
        assert st.sample_counts("mc") == (600, 0)
    assert _same(got["a"], result) and _same(got["b"], result)
