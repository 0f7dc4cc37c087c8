"""SIGINT and SIGTERM to the study verbs (docs/cosim.md, Interruptions).

The first signal stops the verb: ``quadfmu: VERB: interrupted (...)`` on stderr, no
traceback, no FMU blamed (a flight in the verb's own process stops at a step boundary),
the Dask cluster shut down with no worker left running, nothing left in the temporary
folder (no extracted FMU, no Dask scratch space), exit 130 or 143. A SIGINT that arrives
while the LocalCluster starts is not lost (it used to be: the verb then flew to the end).
``sweep`` keeps every run that finished.
"""

from __future__ import annotations

import csv
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.skipif(not (REPO / "fmus" / "QuadrotorPlant.fmu").exists(),
                                reason="fmus/ not built")


class _Verb:
    """A ``quadfmu`` verb in a subprocess, its stderr in a file, its own TMPDIR."""

    def __init__(self, tmp_path: Path, *argv: str):
        self.tmp = tmp_path / "tmp"
        self.tmp.mkdir()
        self.err_path = tmp_path / "stderr.txt"
        env = dict(os.environ, TMPDIR=str(self.tmp))
        with open(self.err_path, "w") as err:
            self.proc = subprocess.Popen([sys.executable, "-m", "orchestrator.cli", *argv],
                                         stdout=subprocess.DEVNULL, stderr=err, env=env,
                                         cwd=REPO)

    @property
    def stderr(self) -> str:
        return self.err_path.read_text()

    def wait_for(self, pattern: str, timeout: float = 120.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if re.search(pattern, self.stderr):
                return
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        self.proc.kill()
        pytest.fail(f"never printed {pattern!r}: {self.stderr[-3000:]}")

    def stop(self, signum: int, timeout: float = 120.0) -> int:
        self.proc.send_signal(signum)
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            pytest.fail(f"still running {timeout} s after the signal: {self.stderr[-3000:]}")

    def leftovers(self) -> tuple[list[str], list[int]]:
        """What is left in the TMPDIR (extracted FMUs, Dask's scratch space ...), and the
        processes still running with it."""
        folders = sorted(p.name for p in self.tmp.iterdir())
        mark = f"TMPDIR={self.tmp}".encode()
        alive = []
        for _ in range(50):  # the workers exit shortly after their nannies
            alive = []
            for entry in Path("/proc").iterdir():
                if entry.name.isdigit():
                    try:
                        if mark in (entry / "environ").read_bytes().split(b"\0"):
                            alive.append(int(entry.name))
                    except OSError:
                        pass
            if not alive:
                break
            time.sleep(0.1)
        return folders, alive


def _assert_clean_stop(verb: _Verb, code: int, name: str, expected: int) -> str:
    err = verb.stderr
    assert code == expected, err[-3000:]
    assert re.search(rf"quadfmu: \w[\w-]*: interrupted \({name}\)", err), err[-3000:]
    for word in ("Traceback", "fmi2DoStep", "Fatal", "FAILED"):
        assert word not in err, err[-3000:]
    folders, alive = verb.leftovers()
    assert folders == [], folders
    assert alive == [], f"processes still running: {alive}"
    return err


def test_sigint_while_the_cluster_starts_is_not_lost(tmp_path):
    verb = _Verb(tmp_path, "compare", "--workers", "2", "--t-end", "20",
                 "--out", str(tmp_path / "out"))
    verb.wait_for(r"starting the executor")
    code = verb.stop(signal.SIGINT, timeout=90)
    _assert_clean_stop(verb, code, "SIGINT", 130)


@pytest.mark.slow
def test_sigterm_while_dask_workers_fly(tmp_path):
    """The workers are busy with 100 s flights: the cluster still shuts down, and the
    busy workers' extracted FMUs are removed (a worker plugin, before the nanny may
    terminate them)."""
    verb = _Verb(tmp_path, "compare", "--workers", "2", "--out", str(tmp_path / "out"))
    verb.wait_for(r"flying on 2 Dask workers")
    time.sleep(3.0)  # both workers inside a flight
    code = verb.stop(signal.SIGTERM, timeout=90)
    _assert_clean_stop(verb, code, "SIGTERM", 143)


def test_flight_in_process_stops_at_a_step_boundary(tmp_path):
    verb = _Verb(tmp_path, "compare", "--workers", "1", "--out", str(tmp_path / "out"))
    verb.wait_for(r"flying in this process")
    time.sleep(1.5)
    code = verb.stop(signal.SIGINT)
    err = _assert_clean_stop(verb, code, "SIGINT", 130)
    found = re.search(r"interrupted \(SIGINT\) at t = ([0-9.e+-]+) s", err)
    assert found, err[-2000:]
    assert 0.0 <= float(found.group(1)) < 100.0


@pytest.mark.slow
def test_sweep_in_process_keeps_the_finished_runs(tmp_path):
    out = tmp_path / "out"
    verb = _Verb(tmp_path, "sweep", str(REPO / "studies" / "robust_table2.toml"),
                 "--workers", "1", "--runs", "2", "--t-end", "3", "--out", str(out))
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:  # three runs journalled
        runs = out / "runs.csv"
        if runs.exists() and len(runs.read_text().splitlines()) >= 4:
            break
        time.sleep(0.05)
    code = verb.stop(signal.SIGTERM)
    err = verb.stderr
    assert code == 143, err[-3000:]
    assert "Traceback" not in err and "Fatal" not in err, err[-3000:]
    assert re.search(r"interrupted: \d+ finished, \d+ cancelled; --resume", err), err[-2000:]
    with open(out / "runs.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert 3 <= len(rows) < 15
    assert {r["status"] for r in rows} == {"ok"}  # no run blamed for the interruption
    assert "**Interrupted**" in (out / "report.md").read_text()
    folders, alive = verb.leftovers()
    assert folders == [] and alive == []


@pytest.mark.slow
def test_second_sigterm_ends_at_once(tmp_path):
    """The second signal ends the verb at once, without a traceback, after removing the
    cluster's scratch folder; no worker outlives it. (A worker busy in a flight may not
    have removed its extracted FMUs yet: ending at once is what was asked.)"""
    verb = _Verb(tmp_path, "compare", "--workers", "2", "--out", str(tmp_path / "out"))
    verb.wait_for(r"flying on 2 Dask workers")
    time.sleep(2.0)
    verb.proc.send_signal(signal.SIGTERM)
    time.sleep(0.2)
    code = verb.stop(signal.SIGTERM, timeout=60)
    err = verb.stderr
    assert code == 143, err[-3000:]
    assert "quadfmu: SIGTERM again: stopped at once" in err
    assert "Traceback" not in err, err[-3000:]
    left, alive = verb.leftovers()
    assert alive == [], f"processes still running: {alive}"
    assert not [name for name in left if not name.startswith("quadfmu_")], left


def _reproduce_in_its_first_flight(tmp_path: Path) -> tuple[_Verb, Path]:
    out = tmp_path / "out"
    verb = _Verb(tmp_path, "reproduce", "--out", str(out), "--t-end", "3", "--seeds", "1",
                 "--refly", "2", "--study-runs", "1")
    verb.wait_for(r"reproduce: paper: quadfmu simulate")
    log_path = out / "paper.log"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:  # the step's run has started (its progress bar)
        if log_path.exists() and "step/s" in log_path.read_text():
            break
        time.sleep(0.02)
    return verb, out


@pytest.mark.slow
def test_second_signal_to_reproduce_ends_its_step_too(tmp_path):
    """The steps run in sessions of their own, so the second signal is passed on to the
    running step as well: nothing keeps running after ``reproduce`` has ended."""
    verb, out = _reproduce_in_its_first_flight(tmp_path)
    verb.proc.send_signal(signal.SIGTERM)
    time.sleep(0.05)
    code = verb.stop(signal.SIGTERM)
    assert code == 143, verb.stderr[-3000:]
    assert "SIGTERM again: stopped at once" in verb.stderr
    _, alive = verb.leftovers()
    assert alive == [], f"processes still running: {alive}"
    # the step was still writing its report when the second signal came (0.05 s after
    # the first): it got that one too
    assert "SIGTERM again: stopped at once" in (out / "paper.log").read_text()


@pytest.mark.slow
def test_reproduce_passes_the_signal_to_its_step(tmp_path):
    """SIGTERM to ``reproduce`` alone (its steps run in sessions of their own): the step
    it runs gets the signal once and stops as its verb does; the report lists the steps
    done and the interrupted one; nothing is left running or in the temporary folder."""
    import json

    verb, out = _reproduce_in_its_first_flight(tmp_path)
    log_path = out / "paper.log"
    code = verb.stop(signal.SIGTERM)
    err = _assert_clean_stop(verb, code, "SIGTERM", 143)
    assert "interrupted during paper" in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["build"]["exit"] == 0 and summary["paper"]["exit"] == "interrupted"
    assert "| paper | interrupted |" in (out / "report.md").read_text()
    log = log_path.read_text()
    assert "Traceback" not in log
    assert "quadfmu: interrupted (SIGTERM) at t = " in log  # the step stopped itself
