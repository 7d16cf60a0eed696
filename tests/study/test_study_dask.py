from pathlib import Path

import pytest
from click.testing import CliRunner

from wmr_opt.cli import cli
from wmr_opt.study.store import StudyStore

STUDIES = Path(__file__).resolve().parents[2] / "studies"


def _results(out):
    with StudyStore(out) as st:
        return {r.id: r.result for r in st.points()}


def _run(args):
    return CliRunner().invoke(cli, ["study", "run", *args, "--quiet", "--no-report"])


@pytest.mark.integration
def test_same_results_on_an_existing_dask_scheduler_and_a_local_cluster(tmp_path):
    from distributed import LocalCluster

    spec = str(STUDIES / "monte_carlo_smoke.toml")
    ref = _run([spec, "--out", str(tmp_path / "ref"), "--workers", "0"])
    assert ref.exit_code == 0, ref.output
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        res = _run([spec, "--out", str(tmp_path / "remote"), "--scheduler",
                    cluster.scheduler_address])
        assert res.exit_code == 0, res.output
        assert "dask" in res.output
    local = _run([spec, "--out", str(tmp_path / "local"), "--dask-local", "2"])
    assert local.exit_code == 0, local.output
    expected = _results(tmp_path / "ref")
    assert _results(tmp_path / "remote") == expected
    assert _results(tmp_path / "local") == expected
    with StudyStore(tmp_path / "local") as st:
        assert st.status()["done"] == 4


def test_missing_dask_is_one_clear_error(monkeypatch):
    import sys

    from wmr_opt.errors import StudyError
    from wmr_opt.study.backends import make_backend

    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    with pytest.raises(StudyError, match=r"wmr-opt\[dask\]"):
        make_backend(dask_local=1)
