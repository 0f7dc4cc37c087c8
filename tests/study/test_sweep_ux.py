"""What a user of ``quadfmu sweep`` reads: the dashboard (only where bokeh can serve it, on
loopback), the caution of a study of few draws, a description that follows the flight
length flown, a replay hint with the real folder, and studies named by packaged name."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import urllib.request
from pathlib import Path
from urllib.parse import urlparse

import pytest

from orchestrator.cli import main
from orchestrator.study.sweep.report import ROUGH_BELOW, rough_note
from tests.study.conftest import sweep


def test_report_cautions_follows_t_end_and_names_the_real_folder(tiny, tmp_path):
    study = tmp_path / "described.toml"
    study.write_text(tiny.read_text().replace(
        'name = "tiny"', 'name = "tiny"\ndescription = "flights of {t_end} s over {draws} draws"'))
    out = tmp_path / "out"
    assert main(["sweep", str(study), "--out", str(out), "--workers", "1",
                 "--t-end", "0.5"]) == 0
    report = (out / "report.md").read_text()
    assert "flights of 0.5 s over 3 draws" in report  # the file says t_end = 1.0
    assert "t_end 0.5 s" in report
    assert f"**Rough statistics: 3 draw(s).** Below {ROUGH_BELOW} draws" in report
    assert "- pid: trajectory `Trajectory.fmu` (" in report  # the files flown
    assert "position `PositionPID.fmu` (" in report
    hint = f"`quadfmu sweep --replay {out.resolve()} --run RUN_ID --out REPLAY_DIR`"
    assert hint in report
    replay = tmp_path / "replay"  # the hint, as printed, replays a run
    assert main(["sweep", "--replay", str(out.resolve()), "--run", "d000000-pid",
                 "--out", str(replay)]) == 0


def test_rough_below_twenty_draws_only():
    assert rough_note(ROUGH_BELOW) == [] and rough_note(200) == []
    assert "Rough statistics: 19 draw(s)" in rough_note(ROUGH_BELOW - 1)[0]


def test_packaged_study_by_name(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("QUADFMU_FMU_CACHE", str(tmp_path / "fmu-cache"))
    out = tmp_path / "named"
    assert main(["sweep", "robust_table2", "--runs", "1", "--t-end", "0.1", "--workers", "1",
                 "--out", str(out)]) == 0
    assert (out / "study.toml").read_text().count('name = "robust_table2"') == 1
    assert "flights of 0.1 s on the paper's circle" in (out / "report.md").read_text()
    capsys.readouterr()
    assert main(["sweep", "robust_tabel2", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "study 'robust_tabel2' not found" in err and "robust_table2" in err


@pytest.mark.slow
def test_dashboard_serves_on_loopback_with_bokeh():
    from orchestrator.study.executor import Executor, dashboard_available

    assert dashboard_available(), "bokeh >= 3.1 is in the test extra"
    with Executor(workers=2) as ex:
        link = ex.dashboard_link
        assert link and urlparse(link).hostname == "127.0.0.1", link
        with urllib.request.urlopen(link, timeout=30) as page:
            body = page.read().decode("utf-8", "replace")
            assert page.status == 200
    assert "bokeh" in body.lower() and "needs bokeh" not in body.lower()


#: run in a Python that cannot import bokeh (a shadow package first on its path)
_NO_BOKEH = """
import json, urllib.error, urllib.request
from orchestrator.study.executor import Executor, dashboard_available
with Executor(workers=2) as ex:
    http = ex.cluster.scheduler.http_server  # Dask's always: /health, /metrics
    pages = {}
    for page in ("status", "health"):
        try:
            with urllib.request.urlopen(f"http://{http.address}:{http.port}/{page}") as r:
                pages[page] = r.status
        except urllib.error.HTTPError as e:
            pages[page] = e.code
    print(json.dumps({"available": dashboard_available(), "link": ex.dashboard_link,
                      "address": http.address, "pages": pages}))
"""


@pytest.mark.slow
def test_without_bokeh_no_dashboard_is_started_nor_linked(tiny, tmp_path):
    shadow = tmp_path / "shadow" / "bokeh"
    shadow.mkdir(parents=True)
    (shadow / "__init__.py").write_text('raise ImportError("bokeh hidden by the test")\n')
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(shadow.parent), *filter(None, [os.environ.get("PYTHONPATH")])]))
    proc = subprocess.run([sys.executable, "-c", _NO_BOKEH], capture_output=True, text=True,
                          env=env, timeout=180)
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    # no dashboard page (not even Dask's "needs bokeh"), its HTTP server on loopback only
    assert got == {"available": False, "link": None, "address": "127.0.0.1",
                   "pages": {"status": 404, "health": 200}}, got
    old = os.environ.get("PYTHONPATH")
    os.environ["PYTHONPATH"] = env["PYTHONPATH"]
    try:
        run = sweep(tiny, "--out", tmp_path / "out", "--workers", "2")
    finally:
        if old is None:
            os.environ.pop("PYTHONPATH")
        else:
            os.environ["PYTHONPATH"] = old
    assert run.returncode == 0, run.stderr
    assert "dashboard:" not in run.stderr and "http" not in run.stderr
    assert 'no dashboard (it needs bokeh: pip install "quadfmu[dashboard]")' in run.stderr
    assert Path(tmp_path / "out" / "report.md").is_file()


def test_a_study_names_a_packaged_assembly(tiny, tmp_path, capsys):
    study = tmp_path / "named.toml"
    text = tiny.read_text()
    start = text.index("assembly = ")
    line = text[start:text.index("\n", start)]
    study.write_text(text.replace(line, 'assembly = "paper"'))
    out = tmp_path / "out"
    assert main(["sweep", str(study), "--runs", "1", "--t-end", "0.1", "--workers", "1",
                 "--out", str(out)]) == 0
    from orchestrator import resources

    stored = (out / "study.toml").read_text()
    assert str(resources.data_dir("assemblies") / "paper.toml") in stored
    study.write_text(text.replace(line, 'assembly = "papr"'))
    capsys.readouterr()
    assert main(["sweep", str(study), "--out", str(tmp_path / "x")]) == 2
    assert "nor a packaged assembly papr.toml or papr.ssp" in capsys.readouterr().err

