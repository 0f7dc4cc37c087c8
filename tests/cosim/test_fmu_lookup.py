"""FMU look-up that explains itself (docs/cosim.md, FMU look-up): the assembly's folder
(or --fmu-dir), then quadfmu's packaged FMUs for bare names; a miss names every place
looked in; FMUs of different builds from different places are refused before the run;
simulate's report names each FMU file flown. Assemblies by packaged name."""

from __future__ import annotations

import dataclasses
import json
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from orchestrator import resources
from orchestrator.cosim import master
from orchestrator.cosim.system.checks import check_assembly
from orchestrator.cosim.system.errors import AssemblyError
from orchestrator.cosim.system.load import load_assembly
from orchestrator.cosim.system.lookup import fmu_build

PACKAGED = resources.fmu_dir()
PAPER = resources.data_dir("assemblies") / "paper.toml"


@pytest.fixture
def copied(tmp_path) -> Path:
    """paper.toml copied into a folder of one's own: its fmu_dir ../fmus does not exist."""
    folder = tmp_path / "mine"
    folder.mkdir()
    shutil.copyfile(PAPER, folder / "paper.toml")
    return folder / "paper.toml"


def rebuilt(src: Path, dest: Path, build: str) -> Path:
    """A copy of ``src`` whose Timing annotation records another build (as an FMU built
    from other sources does); everything else byte for byte."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "modelDescription.xml":
                old = fmu_build(src)
                data = data.replace(f'bundle="{old}"'.encode(), f'bundle="{build}"'.encode())
            zout.writestr(item, data)
    return dest


def fly(assembly: str, cwd: Path) -> tuple[int, bool]:
    """``master.run(assembly, t_end=0.01)`` in a Python of its own (a flight in this
    process would leave the FMUs' bundled pythonfmu in sys.modules for later test files
    that build FMUs); returns (rows, all plant.z finite)."""
    code = ("import sys, numpy as np; from orchestrator.cosim import master; "
            "rec = master.run(sys.argv[1], t_end=0.01); "
            "print(len(rec), bool(np.isfinite(rec['plant.z']).all()))")
    proc = subprocess.run([sys.executable, "-c", code, assembly], capture_output=True,
                          text=True, timeout=120, cwd=cwd)
    assert proc.returncode == 0, proc.stderr
    rows, finite = proc.stdout.split()
    return int(rows), finite == "True"


def test_a_copied_assembly_flies_with_the_packaged_fmus(copied):
    checked = check_assembly(load_assembly(copied, check=False))
    assert {Path(i.path).parent for i in checked.infos.values()} == {PACKAGED.resolve()}
    assert fly(str(copied), copied.parent) == (11, True)


def test_the_assemblys_folder_comes_first(copied, tmp_path):
    own = copied.parent.parent / "fmus"
    own.mkdir()
    shutil.copyfile(PACKAGED / "Trajectory.fmu", own / "Trajectory.fmu")
    checked = check_assembly(load_assembly(copied, check=False))
    assert Path(checked.infos["trajectory"].path) == (own / "Trajectory.fmu").resolve()
    assert Path(checked.infos["plant"].path).parent == PACKAGED.resolve()
    other = tmp_path / "other"  # --fmu-dir replaces the assembly's folder
    other.mkdir()
    shutil.copyfile(PACKAGED / "QuadrotorPlant.fmu", other / "QuadrotorPlant.fmu")
    checked = check_assembly(load_assembly(copied, fmu_dir=other, check=False))
    assert Path(checked.infos["plant"].path) == (other / "QuadrotorPlant.fmu").resolve()
    assert Path(checked.infos["trajectory"].path).parent == PACKAGED.resolve()


def test_a_miss_names_every_place_looked_in(copied):
    a = load_assembly(copied, check=False)
    comps = tuple(dataclasses.replace(c, fmu="Trajectry.fmu") if c.name == "trajectory" else c
                  for c in a.components)
    with pytest.raises(AssemblyError) as err:
        check_assembly(dataclasses.replace(a, components=comps))
    msg = str(err.value)
    assert f"FMU file not found: {copied.parent.parent.resolve() / 'fmus' / 'Trajectry.fmu'}" \
        in msg
    assert 'fmu_dir = "../fmus" of paper.toml, relative to its folder' in msg
    assert f"not among quadfmu's packaged FMUs in {PACKAGED}" in msg
    assert "did you mean 'Trajectory.fmu'?" in msg and "--fmu-dir DIR" in msg


def test_fmus_of_different_builds_from_different_places_are_refused(copied):
    own = copied.parent.parent / "fmus"
    own.mkdir()
    rebuilt(PACKAGED / "PositionASMC.fmu", own / "PositionASMC.fmu", "0" * 64)
    with pytest.raises(AssemblyError) as err:
        master.prepare(copied, master.RunOptions(t_end=0.01))
    msg = str(err.value)
    assert "FMUs of different builds" in msg
    assert str((own / "PositionASMC.fmu").resolve()) in msg and "build 000000000000" in msg
    assert str(PACKAGED.resolve()) in msg and "quadfmu's packaged FMUs" in msg
    shutil.copyfile(PACKAGED / "PositionASMC.fmu", own / "PositionASMC.fmu")  # same build
    checked = master.prepare(copied, master.RunOptions(t_end=0.01))
    assert Path(checked.infos["position"].path).parent == own.resolve()


def test_assemblies_by_packaged_name_from_any_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert fly("paper", tmp_path) == (11, True)
    assert load_assembly("paper.toml", check=False).source == PAPER.resolve()
    with pytest.raises(AssemblyError) as err:
        load_assembly("papr")
    msg = str(err.value)
    assert f"no file {tmp_path / 'papr'}" in msg
    assert f"no packaged assembly papr.toml or papr.ssp in {PAPER.parent}" in msg
    assert "open_loop, paper" in msg


def test_simulate_names_each_fmu_file_flown(copied, tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "orchestrator.cli", "simulate", "--assembly",
                           str(copied), "--t-end", "0.05", "--out", str(out)],
                          capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    flown = json.loads((out / "metrics.json").read_text())["fmus"]
    assert flown == {c: str((PACKAGED / f).resolve()) for c, f in (
        ("trajectory", "Trajectory.fmu"), ("position", "PositionASMC.fmu"),
        ("attitude", "AttitudeMFISMC.fmu"), ("plant", "QuadrotorPlant.fmu"))}
    report = (out / "report.md").read_text()
    for component, path in flown.items():
        assert f"| {component} | `{path}` |" in report


def test_a_given_fmu_folder_must_exist(copied, tmp_path):
    with pytest.raises(AssemblyError, match=r"the FMU folder given \(--fmu-dir\): "
                                            rf"{tmp_path / 'typo'} is not a folder"):
        master.prepare(copied, master.RunOptions(fmu_dir=tmp_path / "typo"))
