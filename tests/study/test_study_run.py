import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

from wmr_opt.cli import cli
from wmr_opt.control.tuned import load_tuned
from wmr_opt.study.export import rows
from wmr_opt.study.runner import run_study
from wmr_opt.study.spec import load_spec, spec_from_dict
from wmr_opt.study.store import StudyStore

STUDIES = Path(__file__).resolve().parents[2] / "studies"


def _results(out):
    with StudyStore(out) as st:
        return {r.id: r.result for r in st.points()}


def _mc_spec(samples=64, batch=8):
    return spec_from_dict({
        "study": {"kind": "montecarlo", "scenario": str(STUDIES / "paper.toml"),
                  "points_per_task": 1},
        "scenario": {"simulation": {"duration_s": 1.5, "rms_after_s": 1.0}},
        "montecarlo": {"samples": samples, "batch": batch,
                       "sinusoid_amplitude_Nm": [0.1, 0.1], "sinusoid_frequency_hz": 1.0},
        "criteria": {"max_error_m": 0.001}})


def test_interrupted_run_resumes_without_redoing_and_matches(tmp_path):
    spec = _mc_spec()
    ref = run_study(spec, tmp_path / "ref", workers=0, show_progress=False)
    assert ref.complete and ref.status["done"] == 9  # 1 vertices point + 8 chunks

    def stop_after_3(count):
        if count == 3:
            raise KeyboardInterrupt

    part = run_study(spec, tmp_path / "cut", workers=0, show_progress=False,
                     on_commit=stop_after_3)
    assert part.interrupted and part.status["done"] == 3
    rest = run_study(spec, tmp_path / "cut", workers=0, show_progress=False)
    assert rest.complete and rest.computed == 6  # nothing finished is recomputed
    assert _results(tmp_path / "cut") == _results(tmp_path / "ref")
    again = run_study(spec, tmp_path / "cut", workers=0, show_progress=False)
    assert again.computed == 0


def test_failed_points_are_recorded_and_retried(tmp_path):
    # A scenario that the workers cannot build: a plant with a negative mass.
    bad = spec_from_dict({"study": {"kind": "sweep", "scenario": str(STUDIES / "paper.toml")},
                          "sweep": {"gamma": [5.0]}})
    broken = bad.__class__(**{**bad.__dict__, "scenario": {**bad.scenario,
                                                           "robot": {"mass_kg": -1.0}}})
    out = run_study(broken, tmp_path, workers=0, show_progress=False)
    assert out.failed == 1 and not out.complete
    assert out.status == {"total": 1, "done": 0, "failed": 1, "pending": 0}
    with StudyStore(tmp_path) as st:
        rec = st.points()[0]
        assert rec.status == "failed" and rec.result is None
        assert "robot.mass_kg" in rec.error and "-1" in rec.error
    fixed = broken.__class__(**{**broken.__dict__, "scenario": bad.scenario})
    # same spec hash: the store accepts it, and the failed point is retried
    assert fixed.hash == broken.hash
    again = run_study(fixed, tmp_path, workers=0, show_progress=False)
    assert again.failed == 0 and again.computed == 1 and again.complete
    assert again.status == {"total": 1, "done": 1, "failed": 0, "pending": 0}
    # the retried point holds what a run that never failed computes
    clean = run_study(fixed, tmp_path / "clean", workers=0, show_progress=False)
    assert clean.complete
    retried = _results(tmp_path)
    assert list(retried.values()) == list(_results(tmp_path / "clean").values())
    assert not any(next(iter(retried.values()))["metrics"]["diverged"])  # 64 vertices


@pytest.fixture(scope="module")
def tune_smoke(tmp_path_factory):
    """``studies/tune_smoke.toml`` run once through the CLI; its output directory."""
    out = tmp_path_factory.mktemp("tune") / "tune"
    res = CliRunner().invoke(cli, ["study", "run", str(STUDIES / "tune_smoke.toml"), "--out",
                                   str(out), "--workers", "0", "--quiet"])
    assert res.exit_code == 0, res.output
    return out


def _csv_lines(out):
    text = CliRunner().invoke(cli, ["study", "export", str(out), "--format", "csv"]).output
    return text.strip().splitlines()


def test_cli_run_status_and_csv_export(tune_smoke):
    out = tune_smoke
    assert (out / "report" / "index.html").exists() and (out / "summary.json").exists()
    st = json.loads(CliRunner().invoke(cli, ["study", "status", str(out), "--json"]).output)
    assert st == {"total": 5, "done": 5, "failed": 0, "pending": 0, "complete": True,
                  "stages": dict.fromkeys(("grid", "refine", "verify_vertices", "verify_mc"),
                                          "done"),
                  "stages_not_reached": []}
    lines = _csv_lines(out)
    assert lines[0].startswith("point_id,stage,seq,status,params,sample")
    with StudyStore(out) as store:
        assert len(lines) == 1 + len(rows(store))


def test_cli_parquet_export_matches_the_csv(tune_smoke, tmp_path):
    pq = pytest.importorskip("pyarrow.parquet", reason="parquet export needs pyarrow")
    res = CliRunner().invoke(cli, ["study", "export", str(tune_smoke), "--format", "parquet",
                                   "--output", str(tmp_path / "t.parquet")])
    assert res.exit_code == 0, res.output
    table = pq.read_table(tmp_path / "t.parquet")
    assert table.num_rows == len(_csv_lines(tune_smoke)) - 1
    assert "rms_error_m" in table.column_names


def test_cli_tuned_config_records_its_verification_and_drives_the_simulator(tune_smoke):
    out = tune_smoke
    tuned = load_tuned(out / "tuned.toml")
    ctl, ver = tuned.controller, tuned.document["verification"]
    assert tuned.verified and ver["passed"] is True and ver["reasons"] == []
    # the vertex record is the verify_vertices point's result: 64 corners, all within 1 mm
    with StudyStore(out) as store:
        vert = store.points(stage="verify_vertices")[0].result
        mc = [r.result for r in store.points(stage="verify_mc")]
    vrec = ver["vertices"]
    assert (vrec["samples"], vrec["failed"], vrec["passed"]) == (64, 0, True)
    assert vrec["failed_by_criterion"] == {}
    assert vrec["worst_max_error_m"] == pytest.approx(max(vert["metrics"]["max_error_m"]))
    assert vrec["worst_max_error_m"] <= 0.001
    assert vrec["worst_t_settle_1mm_s"] == pytest.approx(max(vert["metrics"]["t_settle_1mm_s"]))
    # the Monte Carlo record counts every verification sample (verify_samples = 32)
    mrec = ver["montecarlo"]
    assert sum(len(r["metrics"]["max_error_m"]) for r in mc) == mrec["samples"] == 32
    assert mrec["failures"] == 0 and mrec["required_samples"] == 29
    assert mrec["failure_upper"] == pytest.approx(1 - 0.05 ** (1 / 32), rel=1e-9)
    # the written gains are the refinement's best, every component
    best = json.loads((out / "summary.json").read_text())["refine"]["best"]
    assert list(ctl.gamma) == pytest.approx(best["gamma"])
    assert list(ctl.eta) == pytest.approx(best["eta"]) and ctl.rho == pytest.approx(best["rho"])
    assert list(ctl.boundary_layer) == pytest.approx(best["boundary_layer"])
    sim = CliRunner().invoke(cli, ["simulate", str(STUDIES / "paper.toml"), "--controller",
                                   str(out / "tuned.toml"), "--json"])
    assert sim.exit_code == 0, sim.output
    assert json.loads(sim.output)["scenario"]["controller"]["gamma"] == list(ctl.gamma)


def test_cli_refuses_a_tampered_tuned_config(tune_smoke, tmp_path):
    text = (tune_smoke / "tuned.toml").read_text()
    assert "rho = " in text
    (tmp_path / "bad.toml").write_text(text.replace("rho = ", "rho = 1"))
    bad = CliRunner().invoke(cli, ["simulate", str(STUDIES / "paper.toml"), "--controller",
                                   str(tmp_path / "bad.toml")])
    assert bad.exit_code == 2 and "hash: does not match the content" in bad.output
    assert "bad.toml" in bad.output


def test_cli_refuses_a_store_of_another_spec(tmp_path):
    a = CliRunner().invoke(cli, ["study", "run", str(STUDIES / "gain_sweep_smoke.toml"),
                                 "--out", str(tmp_path), "--workers", "0", "--quiet",
                                 "--no-report"])
    assert a.exit_code == 0, a.output
    b = CliRunner().invoke(cli, ["study", "run", str(STUDIES / "region_smoke.toml"), "--out",
                                 str(tmp_path), "--workers", "0", "--quiet"])
    assert b.exit_code == 2 and "another spec" in b.output and "--fresh" in b.output
    c = CliRunner().invoke(cli, ["study", "run", str(STUDIES / "region_smoke.toml"), "--out",
                                 str(tmp_path), "--workers", "0", "--quiet", "--fresh"])
    assert c.exit_code == 0, c.output


def _children(pid):
    out = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as fh:
                    fields = fh.read().rsplit(")", 1)[1].split()
                if int(fields[1]) == pid:
                    out.append(int(d))
            except OSError:
                pass
    return out


def _alive(pid):
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _done(out):
    if not (out / "store.sqlite").exists():
        return 0
    try:
        with StudyStore(out) as st:
            return st.status()["done"]
    except Exception:  # noqa: BLE001 - the store may be mid-creation
        return 0


def _signal_if_alive(pid, sig):
    try:
        os.kill(pid, sig)
    except ProcessLookupError:
        pass


def _freeze_after_progress(proc, out, done_before, timeout_s=300):
    """Wait until the run in ``proc`` has committed beyond ``done_before``; SIGSTOP its workers.

    Returns the stopped workers and the store's done count once they are stopped: from then
    on at most one result per worker (already in its pipe) can still be committed.
    """
    deadline = time.time() + timeout_s  # a safety net for a hung run, not a timing
    while time.time() < deadline:
        assert proc.poll() is None, "the run ended before it could be interrupted"
        workers = _workers(proc.pid)
        if workers and _done(out) > done_before:
            for w in workers:
                _signal_if_alive(w, signal.SIGSTOP)
            return workers, _done(out)
        time.sleep(0.05)
    raise AssertionError(f"no progress beyond {done_before} done points in {timeout_s} s")


def _ignore_sigint():
    """Run in the child before exec: SIGINT ignored, as a shell starts a background job.

    POSIX shells start asynchronous commands with SIGINT ignored, and Python then installs
    no KeyboardInterrupt handler; ``study run`` takes SIGINT back, so Ctrl-C or
    ``kill -INT`` still stops it cleanly.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _computing(pid):
    """Whether the (stopped) process's main thread is in user space, i.e. not in a syscall
    such as the read that waits for its next task."""
    try:
        with open(f"/proc/{pid}/syscall") as fh:
            return fh.read().split()[0] == "-1"
    except OSError:
        return False


def _workers(pid):
    return [c for c in _children(pid) if _alive(c)
            and "spawn_main" in open(f"/proc/{c}/cmdline").read()]


@pytest.mark.integration
def test_sigkill_and_sigint_of_the_driver_lose_nothing_and_resume_identically(tmp_path):
    spec_file = tmp_path / "mc.toml"
    spec_file.write_text(
        f'[study]\nkind = "montecarlo"\nscenario = "{STUDIES / "paper.toml"}"\n'
        'points_per_task = 1\n[scenario.simulation]\nduration_s = 4.0\nrms_after_s = 2.0\n'
        '[montecarlo]\nsamples = 16000\nbatch = 100\n')
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "wmr_opt", "study", "run", str(spec_file), "--out", str(out),
           "--workers", "2", "--quiet", "--no-report"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    workers, _ = _freeze_after_progress(proc, out, 2)  # >= 3 points done, run unfinished
    assert len(workers) >= 2
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    for w in workers:
        _signal_if_alive(w, signal.SIGCONT)  # a stopped process acts on SIGKILL anyway
    t0 = time.time()
    while any(_alive(w) for w in workers) and time.time() - t0 < 30:  # safety net
        time.sleep(0.1)
    left = {w: open(f"/proc/{w}/cmdline").read()[:120] for w in workers if _alive(w)}
    assert not left, f"orphaned worker processes: {left}"
    with StudyStore(out) as st:
        killed = {r.id: r.result for r in st.points() if r.status == "done"}
        assert st.status()["total"] == 161
    assert len(killed) >= 3

    # Ctrl-C: a clean stop after committing what finished, exit status 130. The signal is
    # sent only once this run has committed a point and its workers are frozen (SIGSTOP),
    # so the run cannot finish before the signal arrives, however loaded the machine.
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_ignore_sigint)
    frozen, before = _freeze_after_progress(proc, out, len(killed))
    assert len(killed) < before and before + len(frozen) < 161, (before, frozen)
    proc.send_signal(signal.SIGINT)
    for w in frozen:
        _signal_if_alive(w, signal.SIGCONT)  # the driver kills them anyway
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    with StudyStore(out) as st:
        interrupted = {r.id: r.result for r in st.points() if r.status == "done"}
    assert all(interrupted[k] == v for k, v in killed.items())  # nothing lost
    assert len(interrupted) > len(killed)

    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert f"{161 - len(interrupted)} computed" in done.stdout  # only the missing points
    ref = tmp_path / "ref"
    subprocess.run([*cmd[:7], str(ref), "--workers", "0", "--quiet", "--no-report"],
                   check=True, capture_output=True, timeout=300)
    assert _results(out) == _results(ref)  # identical to an uninterrupted run


def test_worst_case_search_never_does_worse_than_its_starts(tmp_path):
    spec = load_spec(STUDIES / "worst_case_smoke.toml")
    out = run_study(spec, tmp_path, workers=0, show_progress=False)
    assert out.complete
    with StudyStore(tmp_path) as st:
        found = st.points(stage="search")[0].result
        vert = st.points(stage="vertices")[0].result
    metric = found["metric"]
    assert len(found["start_values"]) == 2
    # the first start is the worst vertex: its value is the vertices' worst case
    assert found["start_values"][0] == pytest.approx(max(vert["metrics"][metric]))
    assert found["value"] >= max(found["start_values"]) - 1e-9
    assert all(b >= a for a, b in zip(found["history"], found["history"][1:], strict=False))
    assert found["history"][-1] == pytest.approx(found["value"])
    lo, hi = 20.6 * 0.8, 20.6 * 1.2
    assert lo - 1e-9 <= found["x"]["mass_kg"] <= hi + 1e-9


@pytest.mark.integration
def test_a_killed_worker_fails_its_points_cleanly_and_they_are_retried(tmp_path):
    spec_file = tmp_path / "mc.toml"
    spec_file.write_text(
        f'[study]\nkind = "montecarlo"\nscenario = "{STUDIES / "paper.toml"}"\n'
        'points_per_task = 1\n[scenario.simulation]\nduration_s = 4.0\nrms_after_s = 2.0\n'
        '[montecarlo]\nsamples = 6000\nbatch = 100\n')
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "wmr_opt", "study", "run", str(spec_file), "--out", str(out),
           "--workers", "2", "--quiet", "--no-report"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    for _ in range(200):  # until a frozen worker is caught computing, not waiting for a task
        workers, before = _freeze_after_progress(proc, out, 1)  # the run cannot finish
        busy = [w for w in workers if _computing(w)]
        if busy:
            break
        for w in workers:
            _signal_if_alive(w, signal.SIGCONT)
    assert busy and before + len(workers) < 61, (busy, before)
    os.kill(busy[0], signal.SIGKILL)  # e.g. the OOM killer, mid-task
    for w in workers:
        _signal_if_alive(w, signal.SIGCONT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 1, stderr
    assert "Traceback" not in stderr and "retried on the next run" in stderr
    with StudyStore(out) as st:
        status = st.status()
        failed = st.points(status="failed")
    assert status["failed"] >= 1 and "worker failed" in failed[0].error
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    with StudyStore(out) as st:
        assert st.status() == {"total": 61, "done": 61, "failed": 0, "pending": 0}
