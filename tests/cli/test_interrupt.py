"""SIGINT and SIGTERM to a running ``quadfmu simulate`` (docs/cosim.md, Interruptions).

The first signal stops the run at the next step boundary: ``interrupted (...) at t = ...
s`` on stderr, a complete and parseable result.csv ending there, a report that says so,
no FMU blamed, no extracted folder left, exit 130 (SIGINT) or 143 (SIGTERM). A second
SIGINT ends the process at once, without a traceback.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from orchestrator.cosim.record import read_csv

REPO = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.skipif(not (REPO / "fmus" / "QuadrotorPlant.fmu").exists(),
                                reason="fmus/ not built")


def _start(tmp_path: Path) -> tuple[subprocess.Popen, Path, Path]:
    out, tmp = tmp_path / "out", tmp_path / "tmp"
    tmp.mkdir()
    env = dict(os.environ, TMPDIR=str(tmp))
    proc = subprocess.Popen(
        [sys.executable, "-m", "orchestrator.cli", "simulate", "--t-end", "120",
         "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=REPO)
    csv = out / "result.csv"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:  # wait until the first chunk is on disk
        if csv.exists() and csv.stat().st_size > 100_000:
            return proc, out, tmp
        if proc.poll() is not None:
            break
        time.sleep(0.05)
    proc.kill()
    pytest.fail(f"the run did not start streaming: {proc.communicate()[1][-2000:]}")


@pytest.mark.parametrize("signum, code", [
    (signal.SIGINT, 130), pytest.param(signal.SIGTERM, 143, marks=pytest.mark.slow)])
def test_first_signal_stops_at_a_step_boundary(tmp_path, signum, code):
    proc, out, tmp = _start(tmp_path)
    proc.send_signal(signum)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == code, stderr[-3000:]
    assert "Traceback" not in stderr and "fmi2DoStep" not in stderr, stderr[-3000:]
    found = re.search(r"interrupted \((SIGINT|SIGTERM)\) at t = ([0-9.e+-]+) s", stderr)
    assert found, stderr[-2000:]
    t_stop = float(found.group(2))
    assert 0.0 < t_stop < 120.0
    rec = read_csv(out / "result.csv")
    assert rec["time"][-1] == pytest.approx(t_stop)
    assert len(rec) == round(t_stop / 1e-3) + 1
    metrics = json.loads((out / "metrics.json").read_text())
    assert "interrupted" in metrics and "failed" not in metrics
    assert "rms_ex" in metrics and metrics["t_end"] == pytest.approx(t_stop)
    assert "interrupted" in (out / "report.md").read_text()
    assert list(tmp.iterdir()) == []  # the extracted FMUs are removed


@pytest.mark.slow
def test_second_sigint_ends_at_once_without_traceback(tmp_path):
    proc, out, tmp = _start(tmp_path)
    proc.send_signal(signal.SIGINT)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr[-3000:]
    assert "Traceback" not in stderr, stderr[-3000:]
    rec = read_csv(out / "result.csv")  # whole lines only: parseable
    assert len(rec) > 1
    assert list(tmp.iterdir()) == []
