"""The catalogue drives the studies: every list of controllers, baselines, laws and
regression runs is derived from orchestrator.fmubuild.catalogue, and laws import no
pythonfmu (they run outside an FMU too)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from orchestrator.fmubuild import catalogue
from orchestrator.fmubuild.catalogue import FMUS, FmuSpec
from orchestrator.resources import data_dir


def test_every_fmu_names_its_law_and_every_controller_its_key():
    for spec in FMUS:
        assert spec.law, spec.name
        assert (spec.key is None) == (spec.role in ("plant", "trajectory")), spec.name
    assert catalogue.PROPOSED == ("asmc", "mfismc")
    assert catalogue.BASELINES == ("pid", "bs", "smc")
    assert catalogue.TABLE2_KEYS == ("proposed", "pid", "bs", "smc")


@pytest.mark.parametrize("law", catalogue.LAWS)
def test_a_law_imports_no_pythonfmu(law):
    """A law module imports with pythonfmu made unimportable (python -I, src on the path)."""
    import fmu_base

    src = str(Path(fmu_base.__file__).resolve().parents[1])  # the bundled packages' top
    code = ("import sys; sys.modules['pythonfmu'] = None; "
            f"sys.path.insert(0, {src!r}); import importlib; importlib.import_module({law!r}); "
            "bad = sorted(m for m in sys.modules if m.startswith('pythonfmu') and "
            "sys.modules[m] is not None); print(bad); sys.exit(1 if bad else 0)")
    proc = subprocess.run([sys.executable, "-I", "-c", code], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0, f"{law}: {proc.stdout}{proc.stderr}"


def test_regress_runs_are_the_manifests_and_fly_every_fmu():
    """The runs derived from the catalogue are the ones the committed references recorded
    (tests/data/regress/manifest.json), and each FMU is fed from one of them."""
    from orchestrator.study.regress import CASES, RUNS

    manifest = json.loads((data_dir("regress") / "manifest.json").read_text())
    assert {k: list(v) for k, v in RUNS.items()} == manifest["closed_loop"]["runs"]
    assert list(RUNS) == list(manifest["closed_loop"]["runs"])
    assert set(CASES) == {s.name for s in FMUS}
    assert {name: case["run"] for name, case in manifest["fmus"].items()} == {
        name: run for name, (run, _) in CASES.items()}


def test_a_new_position_controller_follows_everywhere(monkeypatch):
    """One more catalogue entry gives one more key, baseline, Table 2 row and regress run."""
    extra = FmuSpec("PositionLQR", "controller_fmu.position_lqr", "position", "lqr",
                    law="controller_fmu.laws.lqr", baseline=True)
    monkeypatch.setattr(catalogue, "FMUS", (*FMUS, extra))
    assert catalogue.files_by_key("position")["lqr"] == "PositionLQR.fmu"
    runs = catalogue.regress_runs()
    assert runs["lqr"] == ("lqr", "mfismc")
    assert list(runs) == ["paper", "pid", "bs", "smc", "lqr"]
    assert catalogue.table2_row("PositionLQR", "AttitudeMFISMC") == "lqr"
    assert catalogue.table2_row("PositionLQR", "AttitudePID") is None


def test_the_studies_lists_are_the_catalogues():
    from orchestrator.study import report
    from orchestrator.study.compare import options as compare_options
    from orchestrator.study.sweep import model
    from orchestrator.study.tune_baselines.options import LAWS

    assert LAWS == catalogue.BASELINES
    assert model.POSITIONS == catalogue.POSITION_KEYS
    assert model.ATTITUDES == catalogue.ATTITUDE_KEYS
    assert model.TABLE2_KEYS == catalogue.TABLE2_KEYS
    assert set(report.PAPER_TABLE2) == set(catalogue.TABLE2_KEYS)
    assert set(report.PAPER_ROW_TITLES) == set(catalogue.TABLE2_KEYS)
    assert report.PAPER_ROW_OF == {
        ("PositionASMC", "AttitudeMFISMC"): "proposed", ("PositionPID", "AttitudeMFISMC"): "pid",
        ("PositionBS", "AttitudeMFISMC"): "bs", ("PositionSMC", "AttitudeMFISMC"): "smc"}
    for k in catalogue.BASELINES:
        assert compare_options.CONTROLLERS[k] == (catalogue.by_key("position", k).title, k, {})
        assert compare_options.PAPER_KEY[k] == k


def test_a_baseline_must_be_a_position_controller():
    with pytest.raises(ValueError, match="a baseline is a position controller"):
        FmuSpec("AttitudeX", "controller_fmu.attitude_x", "attitude", "x", baseline=True)


@pytest.mark.parametrize("key", catalogue.BASELINES)
def test_every_baseline_has_what_its_studies_read(key):
    """A baseline (``baseline=True``) is a row of the paper's Table 2 and is tuned by
    ``tune-baselines``: its paper row, its tuning knobs and placeholders and its committed
    gains must exist (docs/controllers.md, Adding a position controller)."""
    from orchestrator.resources import controller_data
    from orchestrator.study.report import PAPER_TABLE2
    from orchestrator.study.tune_baselines.options import KNOBS, PLACEHOLDERS

    assert key in PAPER_TABLE2, f"orchestrator/study/report.py: PAPER_TABLE2 has no {key!r}"
    assert key in KNOBS and key in PLACEHOLDERS, (
        f"orchestrator/study/tune_baselines/options.py: no KNOBS/PLACEHOLDERS for {key!r}")
    gains = json.loads(controller_data("baseline_gains.json").read_text())["gains"]
    assert key in gains, f"src/controller_fmu/data/baseline_gains.json: no gains for {key!r}"
