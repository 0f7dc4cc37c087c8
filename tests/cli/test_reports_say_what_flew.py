"""Reports say what flew and show units (docs/experiments.md, Comparison; docs/ports.md):

- the controllers (FMU, key, preset) in metrics.json, report.md and every figure title;
- the paper's Table 2 row of the (position, attitude) pair that flew, and none where the
  paper has none or where the scenario is not the paper's, with the reason;
- signals in panels by unit, units on every axis and in every metrics table, degrees for
  people and radians in the data files;
- ``--position`` / ``--attitude`` take an FMU path, refused before the run, naming what
  is missing, unless the FMU has the role's ports.
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

REPO = Path(__file__).resolve().parents[2]
PAPER = REPO / "assemblies" / "paper.toml"


def quadfmu(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, cwd=REPO)


@pytest.fixture(scope="module")
def fmu_dir(built_fmus):
    return next(iter(built_fmus.values())).parent


def plan_of(fmu_dir, position=None, attitude=None, **options):
    from orchestrator.cosim import master
    from orchestrator.cosim.system.load import load_assembly
    from orchestrator.study import report
    from orchestrator.study.common import swap_roles

    a = swap_roles(load_assembly(PAPER, fmu_dir=fmu_dir, check=False), position, attitude)
    return report.metrics_plan(master.prepare(a, master.RunOptions(**options)))


def test_asmc_preset_names_agree_with_the_law():
    from controller_fmu.laws.rbf import PRESETS
    from orchestrator.study.report import ASMC_PRESETS

    assert ASMC_PRESETS == PRESETS


@pytest.mark.parametrize(("position", "attitude", "row", "flown"), [
    (None, None, "proposed", "PositionASMC (asmc, preset paper) + AttitudeMFISMC (mfismc)"),
    ("pid", None, "pid", "PositionPID (pid) + AttitudeMFISMC (mfismc)"),
    ("bs", None, "bs", "PositionBS (bs) + AttitudeMFISMC (mfismc)"),
    ("smc", "mfismc", "smc", "PositionSMC (smc) + AttitudeMFISMC (mfismc)"),
])
def test_the_paper_row_is_the_pairs(fmu_dir, position, attitude, row, flown):
    plan = plan_of(fmu_dir, position, attitude)
    assert (plan.paper_row, plan.no_paper_row, plan.flown) == (row, "", flown)


def test_the_preset_is_named_and_kept_in_the_proposed_row(fmu_dir):
    plan = plan_of(fmu_dir, params={"position.preset": 1})
    assert plan.paper_row == "proposed"
    assert plan.flown.startswith("PositionASMC (asmc, preset active)")


@pytest.mark.parametrize(("change", "why"), [
    (dict(attitude="pid"), "no row for PositionASMC with AttitudePID"),
    (dict(position="pid", attitude="pid"), "no row for PositionPID with AttitudePID"),
    (dict(t_end=5.0), "it runs 0 to 5 s, Table 2 is over 0 to 100 s"),
    (dict(params={"plant.noise_std": 0.005}), "measurement noise is on (plant.noise_std = "),
    (dict(params={"trajectory.shape": 1}), "its trajectory is not the paper's circle"),
    (dict(params={"plant.m": 1.2}), "the plant is not the paper's (plant.m set)"),
    (dict(ordering="jacobi"), "it runs jacobi"),
])
def test_no_row_where_the_paper_has_none(fmu_dir, change, why):
    plan = plan_of(fmu_dir, **change)
    assert plan.paper_row is None
    assert why in plan.no_paper_row, plan.no_paper_row


def test_a_parameter_set_to_its_default_keeps_the_row(fmu_dir):
    assert plan_of(fmu_dir, params={"plant.noise_std": 0.0, "plant.m": 1.5}).paper_row == \
        "proposed"


def test_signal_panels_group_by_unit_and_split_by_magnitude():
    from orchestrator.study.report import signal_panels

    n = 50
    names = ["time", "p.phi", "p.p", "p.w1", "p.T_act", "g.Fd_x", "g.k"]
    rec = np.zeros(n, dtype=[(c, float) for c in names])
    rec["p.phi"] = 0.1
    rec["p.p"] = np.linspace(-0.5, 0.5, n)
    rec["p.w1"] = 600.0
    rec["p.T_act"] = 15.0
    rec["g.Fd_x"] = 0.1
    rec["g.k"] = 2.0
    units = {"p.phi": "rad", "p.p": "rad/s", "p.w1": "rad/s", "p.T_act": "N", "g.Fd_x": "N"}
    panels = signal_panels(rec, units)
    assert {k: sorted(v) for k, v in panels.items()} == {
        "[deg]": ["p.phi"], "[deg/s]": ["p.p"], "[rad/s]": ["p.w1"],
        "[N] (1/2)": ["g.Fd_x"], "[N] (2/2)": ["p.T_act"], "[no unit declared]": ["g.k"]}
    assert_allclose(panels["[deg]"]["p.phi"], math.degrees(0.1), rtol=1e-15)
    assert_allclose(panels["[deg/s]"]["p.p"].max(), math.degrees(0.5), rtol=1e-15)
    assert_allclose(panels["[rad/s]"]["p.w1"], 600.0, rtol=0)  # rotor speeds stay rad/s


def test_report_names_the_controllers_everywhere_with_units(fmu_dir, tmp_path, monkeypatch):
    """A short PID run through simulate_report: every figure title names what flew, every
    axis has a unit, the metrics table has units and shows metrics.json's radians in deg."""
    from orchestrator.cosim import master
    from orchestrator.cosim.system.load import load_assembly
    from orchestrator.study import report
    from orchestrator.study.common import swap_roles

    a = swap_roles(load_assembly(PAPER, fmu_dir=fmu_dir, check=False), "pid", None)
    checked = master.prepare(a, master.RunOptions(t_end=0.3))
    plan = report.metrics_plan(checked)
    rec = master.simulate(checked)
    seen = {}
    save = report.save_figure

    def keep(fig, path, dpi=110):
        seen[Path(path).name] = (
            [ax.get_title() for ax in fig.axes if ax.get_title()],
            [ax.get_ylabel() for ax in fig.axes if ax.get_ylabel()],
            len(fig.axes))
        save(fig, path, dpi)

    monkeypatch.setattr(report, "save_figure", keep)
    m = report.simulate_report(rec, tmp_path, {"assembly": str(PAPER)}, plan=plan)
    assert sorted(seen) == sorted(["signals.png", "path3d.png", "position_errors.png",
                                   "euler_angles.png", "attitude_errors.png", "actuation.png"])
    for name, (titles, ylabels, n_axes) in seen.items():
        assert any("PositionPID (pid) + AttitudeMFISMC (mfismc)" in t for t in titles), name
        if name != "path3d.png":
            assert len(ylabels) == n_axes, (name, ylabels)
            assert all("[" in y and "]" in y for y in ylabels), (name, ylabels)
    assert len(seen["signals.png"][1]) >= 8  # m, m/s, deg, deg/s, N, N.m, rad/s, 1 ...
    written = json.loads((tmp_path / "metrics.json").read_text())
    assert written["controllers"]["position"] == {
        "component": "position", "fmu": "PositionPID", "file": "PositionPID.fmu", "key": "pid",
        "preset": None}
    assert written["paper_table2"] == {"row": None, "why_not": "the scenario is not the "
                                       "paper's: it runs 0 to 0.3 s, Table 2 is over 0 to 100 s"}
    assert written["units"]["mae_ephi"] == "rad" and written["units"]["rms_ex"] == "m"
    text = (tmp_path / "report.md").read_text()
    assert "| position | position | PositionPID (`PositionPID.fmu`) | pid | – |" in text
    assert "No row of the paper's Table 2 to compare with" in text
    assert "in radians" in text
    row = next(line for line in text.splitlines() if line.startswith("| mae_ephi |"))
    value, unit = row.split("|")[2:4]
    assert unit.strip() == "deg"
    assert_allclose(float(value), math.degrees(m["mae_ephi"]), rtol=1e-5)
    row = next(line for line in text.splitlines() if line.startswith("| max_abs_ez |"))
    assert row.split("|")[3].strip() == "m"


def test_position_and_attitude_take_an_fmu_path(fmu_dir, tmp_path):
    own = tmp_path / "MyPosition.fmu"
    shutil.copy(fmu_dir / "PositionPID.fmu", own)
    out = tmp_path / "run"
    proc = quadfmu("simulate", "--fmu-dir", fmu_dir, "--t-end", "0.1", "--position", own,
                   "--out", out)
    assert proc.returncode == 0, proc.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["controllers"]["position"]["file"] == "MyPosition.fmu"
    assert "PositionPID (`MyPosition.fmu`)" in (out / "report.md").read_text()


@pytest.mark.parametrize(("flag", "fmu", "said"), [
    ("--position", "AttitudePID.fmu",
     "AttitudePID ({dir}/AttitudePID.fmu) cannot play the position controller: inputs "
     "missing: xd yd zd vxd vyd vzd axd ayd azd x y z vx vy vz; outputs missing: T; phid is "
     "'input', not an output; thetad is 'input', not an output"),
    ("--attitude", "QuadrotorPlant.fmu", "inputs missing: phid thetad psid dpsid ddpsid; phi "
     "is 'output', not an input;"),
    ("--attitude", "nothing.fmu", "nothing.fmu does not exist; give a key (mfismc, pid) or the "
     "path of an .fmu file"),
])
def test_an_fmu_without_the_roles_ports_is_refused_before_the_run(fmu_dir, tmp_path, flag,
                                                                   fmu, said):
    out = tmp_path / "run"
    proc = quadfmu("simulate", "--fmu-dir", fmu_dir, "--t-end", "0.1", flag, fmu_dir / fmu,
                   "--out", out)
    assert proc.returncode == 2, proc.stderr
    assert said.format(dir=fmu_dir) in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (out / "result.csv").exists()


@pytest.mark.slow
def test_a_pid_run_is_tabled_against_the_papers_pid_row(fmu_dir, tmp_path):
    """docs/cli.md: after --position pid the report compares with the paper's PID row."""
    out = tmp_path / "pid"
    proc = quadfmu("simulate", "--fmu-dir", fmu_dir, "--position", "pid", "--out", out)
    assert proc.returncode == 0, proc.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["paper_table2"] == {"row": "pid", "title": "PID", "rms_ex": 0.03522,
                                 "rms_ey": 0.05027, "rms_ez": 0.14620}
    text = (out / "report.md").read_text()
    assert "| RMS error | this run [m] | paper, PID (Table 2) [m] |" in text
    assert f"| e_x | {m['rms_ex']:.5f} | 0.03522 |" in text
    assert "0.02491" not in text  # not the proposed row


def test_sweep_box_plots_and_tables_carry_units(tmp_path, monkeypatch):
    """The sweep's box plots: the metric's unit on the axis, angles in degrees (runs.csv
    keeps radians)."""
    from orchestrator.study.sweep import report as sweep_report

    rows = [{"variant": v, "draw": d, "status": "ok", "max_abs_ephi_after_2s": 0.01 * (d + 1),
             "rms_ex": 0.02} for v in ("a", "b") for d in range(3)]
    seen = {}

    def keep(fig, path, dpi=100):
        ax = fig.axes[0]
        seen[Path(path).name] = (ax.get_ylabel(), [line.get_ydata() for line in ax.lines])

    monkeypatch.setattr(sweep_report, "save_figure", keep)
    sweep_report._boxplot(rows, ["a", "b"], "max_abs_ephi_after_2s", tmp_path / "phi.png")
    sweep_report._boxplot(rows, ["a", "b"], "rms_ex", tmp_path / "x.png")
    label, lines = seen["phi.png"]
    assert label == "max_abs_ephi_after_2s [deg]"
    top = max(float(np.max(y)) for y in lines)
    assert_allclose(top, math.degrees(0.03), rtol=1e-12)  # the largest draw, in degrees
    assert seen["x.png"][0] == "rms_ex [m]"
