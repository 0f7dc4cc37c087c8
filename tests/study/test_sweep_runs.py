"""quadfmu sweep end to end with real FMUs and real Dask clusters (tiny studies)."""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from orchestrator.cli import main
from tests.study.conftest import TINY, assert_same_rows, rows, sweep

#: Dask's own command line (``dask scheduler``, ``dask worker``), beside this Python.
DASK = str(Path(sys.executable).with_name("dask")) if Path(sys.executable).with_name(
    "dask").exists() else (shutil.which("dask") or "dask")


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


@pytest.fixture(scope="module")
def serial_flown(tmp_path_factory):
    """The tiny study flown once per module in this process (--workers 1), its FMU cache
    its own; with the bytes of every file it wrote."""
    base = tmp_path_factory.mktemp("serial")
    study = base / "tiny.toml"
    study.write_text(TINY)
    out = base / "serial"
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("QUADFMU_FMU_CACHE", str(base / "fmu-cache"))
        assert main(["sweep", str(study), "--out", str(out), "--workers", "1"]) == 0
    return out, _snapshot(out)


@pytest.fixture
def serial(serial_flown):
    """The serial study's folder; each test that uses it must leave it as it was (the
    module shares one flight), which is checked after the test."""
    out, files = serial_flown
    yield out
    assert _snapshot(out) == files, f"a test changed the shared serial study in {out}"


def test_serial_study_writes_everything(serial):
    got = rows(serial)
    assert [r["run_id"] for r in got] == [f"d{d:06d}-{v}" for d in range(3)
                                          for v in ("asmc", "pid")]
    assert all(r["status"] == "ok" for r in got)
    assert got[0]["plant.m"] == got[1]["plant.m"] and got[0]["plant.seed"] == got[1]["plant.seed"]
    report = (serial / "report.md").read_text()
    assert "Paired comparison" in report and "Robust Table 2" in report
    assert (serial / "box_rms_ex.png").stat().st_size > 0
    assert (serial / "runs.csv").read_text().count("\n") == 7


def test_replayed_run_equals_its_row(serial, tmp_path):
    out = tmp_path / "replay"
    assert main(["sweep", "--replay", str(serial), "--run", "d000001-pid",
                 "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    row = next(r for r in rows(serial) if r["run_id"] == "d000001-pid")
    for key in ("rms_ex", "rms_ey", "rms_ez", "effort_M", "saturated_steps_after_1s"):
        assert metrics[key] == row[key]
    assert (out / "result.csv").is_file()
    # the replay's report says what flew, and tables no paper row for a drawn plant
    assert metrics["controllers"]["position"]["fmu"] == "PositionPID"
    assert metrics["paper_table2"]["row"] is None
    assert "scenario is not the paper's" in metrics["paper_table2"]["why_not"]
    assert main(["sweep", "--replay", str(serial), "--run", "d000009-pid",
                 "--out", str(out)]) == 2


def test_changed_study_refused_by_resume(serial, tiny, capsys):
    assert main(["sweep", str(tiny), "--out", str(serial), "--resume", "--t-end", "2"]) == 2
    assert "t_end" in capsys.readouterr().err
    changed = tiny.with_name("changed.toml")
    changed.write_text(tiny.read_text().replace("seed = 11", "seed = 12"))
    assert main(["sweep", str(changed), "--out", str(serial), "--resume"]) == 2
    assert "'seed'" in capsys.readouterr().err
    assert main(["sweep", str(tiny), "--out", str(serial)]) == 2  # no silent overwrite


def test_failing_run_is_recorded_and_the_others_complete(tiny, tmp_path):
    text = tiny.read_text().replace("draws = 3", "draws = 2") + (
        '\n[[variants]]\nname = "tilted"\nposition = "pid"\n'
        'set = { "plant.theta0" = 1.5 }\n')
    study = tmp_path / "fail.toml"
    study.write_text(text)
    out = tmp_path / "fail"
    assert main(["sweep", str(study), "--out", str(out), "--workers", "1"]) == 0
    got = {r["run_id"]: r for r in rows(out)}
    assert len(got) == 6
    for d in range(2):
        bad = got[f"d{d:06d}-tilted"]
        assert bad["status"] == "failed" and "theta0" in bad["reason"]
        assert math.isnan(bad["rms_ex"])
        assert got[f"d{d:06d}-asmc"]["status"] == "ok"
    assert "Failed runs" in (out / "report.md").read_text()


@pytest.mark.slow
def test_local_cluster_gives_the_serial_rows(serial, tiny, tmp_path):
    out = tmp_path / "cluster"
    proc = sweep(tiny, "--out", out, "--workers", "2")
    assert proc.returncode == 0, proc.stderr
    assert "dashboard" in proc.stderr
    assert_same_rows(rows(out), rows(serial))


@pytest.fixture
def scheduler(tmp_path):
    """A real Dask scheduler and two one-thread workers, as separate processes."""
    file = tmp_path / "scheduler.json"
    procs = []

    def start(*args):
        procs.append(subprocess.Popen([DASK, *args], stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL, env=dict(os.environ)))

    try:
        start("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
              "--scheduler-file", str(file))
        deadline = time.monotonic() + 60
        while not file.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        assert file.exists(), "the scheduler did not start"
        for _ in range(2):
            start("worker", "--scheduler-file", str(file), "--nthreads", "1",
                  "--no-dashboard", "--nworkers", "1")
        from distributed import Client

        with Client(scheduler_file=str(file), timeout="30s") as client:
            client.wait_for_workers(2, timeout=90)
            address = client.scheduler.address
        yield address
    finally:
        for p in reversed(procs):
            p.send_signal(signal.SIGINT)
        for p in reversed(procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=10)


@pytest.mark.slow
def test_scheduler_and_separate_workers_give_the_serial_rows(serial, tiny, tmp_path,
                                                             scheduler):
    out = tmp_path / "remote"
    proc = sweep(tiny, "--out", out, "--scheduler", scheduler)
    assert proc.returncode == 0, proc.stderr
    assert "2 Dask workers" in proc.stderr
    assert_same_rows(rows(out), rows(serial))


@pytest.mark.slow
def test_interrupted_then_resumed_gives_the_same_rows(tiny, tmp_path):
    study = tmp_path / "longer.toml"
    study.write_text(tiny.read_text().replace("draws = 3", "draws = 8"))
    out = tmp_path / "cut"
    cmd = [sys.executable, "-c", "import sys; from orchestrator.cli import main; "
           "sys.exit(main())", "sweep", str(study), "--out", str(out), "--workers", "2"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        journal = out / "runs.csv"
        while time.monotonic() < deadline and proc.poll() is None:
            if journal.exists() and journal.read_text().count("\n") >= 4:  # header + 3 rows
                break
            time.sleep(0.1)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=90)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
    assert proc.returncode == 130, err
    assert "interrupted: " in err and "cancelled" in err
    kept = rows(out)
    assert 3 <= len(kept) < 16
    assert (out / "report.md").is_file()
    again = sweep("--out", out, "--resume", "--workers", "2")
    assert again.returncode == 0, again.stderr
    full = tmp_path / "full"
    assert main(["sweep", str(study), "--out", str(full), "--workers", "1"]) == 0
    assert_same_rows(rows(out), rows(full))
    assert_same_rows(kept, [r for r in rows(full) if r["run_id"] in {k["run_id"] for k in kept}])
