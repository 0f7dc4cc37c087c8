"""Issue 11, point 9: an FMU's DefaultExperiment gives ``t_end`` and ``step`` where the
assembly states none; FMUs that disagree with a silent assembly are refused."""

from __future__ import annotations

import pytest

from orchestrator.cosim.system.checks import check_assembly
from orchestrator.cosim.system.errors import AssemblyError
from orchestrator.cosim.system.load import load_assembly
from orchestrator.cosim.system.model import Assembly, Component, Experiment
from orchestrator.cosim.system.toml_reader import parse_assembly
from orchestrator.study.common import FMU_DIR


def trajectory(step=None, t_end=None, extra=()) -> Assembly:
    return Assembly(
        name="de",
        experiment=Experiment(step=step, t_end=t_end),
        components=(Component("trajectory", "Trajectory.fmu"), *extra),
        fmu_dir=FMU_DIR,
    )


def test_default_experiment_fills_what_the_assembly_omits():
    checked = check_assembly(trajectory())  # Trajectory.fmu: stop 10, step 0.001
    assert (checked.t_end, checked.step, checked.n_steps) == (10.0, 0.001, 10000)
    checked = check_assembly(trajectory(step=0.01))
    assert (checked.t_end, checked.step) == (10.0, 0.01)
    checked = check_assembly(trajectory(t_end=2.0))
    assert (checked.t_end, checked.step) == (2.0, 0.001)


def test_toml_without_experiment_table_reads():
    asm = parse_assembly({"fmu_dir": str(FMU_DIR),
                          "components": {"trajectory": {"fmu": "Trajectory.fmu"}}})
    assert asm.experiment.t_end is None and asm.experiment.step is None
    assert check_assembly(asm).n_steps == 10000


def test_disagreeing_fmus_and_a_silent_assembly_are_refused(tmp_path):
    from tests.cosim.t11_common import qf_test_build

    fmus = qf_test_build.build_test_fmus(tmp_path)  # pythonfmu: no DefaultExperiment
    other = Component("g", str(fmus["gain"]))
    asm = trajectory(extra=(other,))
    assert check_assembly(asm).t_end == 10.0  # an FMU that gives none does not count
    paper = load_assembly(FMU_DIR.parent / "assemblies" / "paper.toml", check=False)
    silent = Assembly(name="x", experiment=Experiment(step=None, t_end=None),
                      components=(Component("g", str(fmus["gain"])),), fmu_dir=FMU_DIR)
    with pytest.raises(AssemblyError, match="no 't_end': the assembly gives none and no "
                                            "FMU's DefaultExperiment has a stopTime"):
        check_assembly(silent)
    assert paper.experiment.t_end == 100.0  # the paper's assembly states its own


def test_fmus_that_disagree_are_named(tmp_path):
    import zipfile

    src = FMU_DIR / "Trajectory.fmu"
    dst = tmp_path / "Trajectory20.fmu"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info.filename)
            if info.filename == "modelDescription.xml":
                data = data.replace(b'stopTime="10"', b'stopTime="20"')
            zout.writestr(info, data)
    asm = trajectory(extra=(Component("other", str(dst)),))
    with pytest.raises(AssemblyError) as info:
        check_assembly(asm)
    text = str(info.value)
    assert "DefaultExperiment stopTime disagree" in text
    assert "trajectory (Trajectory.fmu) 10.0" in text and "other (Trajectory20.fmu) 20.0" in text
    assert check_assembly(trajectory(t_end=3.0, extra=(Component("other", str(dst)),)))
