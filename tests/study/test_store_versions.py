"""A store re-opened by another code version drops the old version's points."""

from __future__ import annotations

import logging

from wmr_opt.study.store import StudyStore


def test_points_of_another_code_version_are_discarded(tmp_path, caplog):
    with StudyStore(tmp_path, "spec", {"study": {}}, "v1") as store:
        store.register("mc", [("a", {"size": 2}), ("b", {"size": 2})])
        store.commit_result("a", {"metrics": {}}, 0.1)
        store.stop_stage("mc", {"verdict": "x"})
    with StudyStore(tmp_path, "spec", {"study": {}}, "v1") as store:
        assert [p.id for p in store.points()] == ["a"]  # same version: kept
        assert store.stop_record("mc") == {"verdict": "x"}
    with caplog.at_level(logging.WARNING), StudyStore(tmp_path, "spec", {"study": {}},
                                                      "v2") as store:
        assert store.points() == []
        assert store.stop_record("mc") is None
        assert store.meta()["code_version"] == "v2"
    assert "discarded" in caplog.text
