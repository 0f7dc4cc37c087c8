"""Issue 11, point 6: ``quadfmu simulate`` on any assembly and any record list.

Through the CLI in a subprocess: an assembly of non-quadrotor FMUs (every type, an FMU
that ends the simulation, a C FMU that warns) and the paper's assembly with the
``[record]`` example of docs/cosim.md, The assembly file. Metrics that the roles or the
record do not allow are left out before the run, with the reason in metrics.json,
report.md and on stderr.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from orchestrator.cosim.record import read_csv
from orchestrator.cosim.system.model import Assembly, Component, Connection, Experiment
from orchestrator.cosim.system.toml_writer import write_assembly
from tests.cosim.t11_common import t11_fmus

REPO = Path(__file__).resolve().parents[2]


def quadfmu(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, cwd=REPO)


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return t11_fmus(tmp_path_factory)


def test_generic_assembly_gives_csv_figure_metrics_and_report(fmus, tmp_path):
    asm = Assembly(
        name="generic",
        experiment=Experiment(step=0.1, t_end=1.0, ordering="gauss-seidel",
                              order=("t", "st", "c")),
        components=(
            Component("t", fmus["types"].name),
            Component("st", fmus["stop"].name, parameters={"stop_at": 0.6}),
            Component("c", fmus["cstatus"].name, parameters={"warn_every": 2}),
        ),
        connections=(Connection("t", "c", (("y_real", "u"),)),),
        record=("t.y_*", "st.y", "c.y"),
        fmu_dir=fmus["types"].parent,
    )
    path = write_assembly(asm, tmp_path / "generic.toml")
    out = tmp_path / "run"
    proc = quadfmu("simulate", "--assembly", path, "--out", out, "--set", "t.p_str=hello",
                   "--set", "t.p_bool=true")
    assert proc.returncode == 0, proc.stderr
    assert "component 'st' ended the simulation at t = 0.6000000000000001 s" in proc.stderr
    assert "fmi2Warning" in proc.stderr
    assert "metric position errors (rms_e*, max_abs_e*) left out: the assembly has no " \
           "component of role 'trajectory', 'plant'" in proc.stderr
    rec = read_csv(out / "result.csv")
    assert len(rec) == 7 and rec["t.y_str"][0] == "hello" and rec["t.y_bool"][0] == 1.0
    m = json.loads((out / "metrics.json").read_text())
    assert m["n_rows"] == 7 and m["ended_by"] == "st" and m["warnings"] == 3
    assert set(m["metrics_left_out"]) == {
        "position errors (rms_e*, max_abs_e*)", "attitude errors (mae_e*, max_abs_e*_after_2s)",
        "control effort (effort_M, saturated_steps*)", "chattering (chattering_M)"}
    report = (out / "report.md").read_text()
    assert "signals.png" in report and "Metrics left out" in report
    assert "st ended the simulation" in report
    assert (out / "signals.png").stat().st_size > 0


def test_readme_record_example_runs_and_says_what_it_left_out(tmp_path):
    text = (REPO / "assemblies" / "paper.toml").read_text()
    text = text.replace('fmu_dir = "../fmus"', f'fmu_dir = "{REPO / "fmus"}"')
    text += '\n[record]\nsignals = ["plant.*", "position.T"]\n'
    path = tmp_path / "paper_record.toml"
    path.write_text(text)
    out = tmp_path / "run"
    proc = quadfmu("simulate", "--assembly", path, "--t-end", "0.2", "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert "the record has no column trajectory.xd, trajectory.yd, trajectory.zd" in proc.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert "rms_ex" not in m and m["n_rows"] == 201
    assert "position errors (rms_e*, max_abs_e*)" in m["metrics_left_out"]
    names = read_csv(out / "result.csv").dtype.names
    assert "position.T" in names and "plant.x" in names
    for f in ("path3d.png", "actuation.png", "signals.png", "report.md"):
        assert (out / f).exists(), f
