"""SSP export and import: schema validity, round trip, runs, other tools' archives, refusals."""

from __future__ import annotations

import io
import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from orchestrator.cosim import master
from orchestrator.cosim.system.checks import check_assembly
from orchestrator.cosim.system.errors import AssemblyError
from orchestrator.cosim.system.load import load_assembly
from orchestrator.cosim.system.ssp_format import NS, SSD_NAME
from orchestrator.cosim.system.ssp_reader import read_ssp
from orchestrator.cosim.system.ssp_writer import write_ssp
from orchestrator.cosim.system.units import parse_unit

REPO = Path(__file__).resolve().parents[2]
PAPER = REPO / "assemblies" / "paper.toml"
PARAMS = {"plant.m": 1.6, "plant.seed": 7, "plant.noise_std": 1e-3, "position.seed": 3,
          "attitude.k1_phi": 5.5, "trajectory.radius": 0.55}


@pytest.fixture(scope="module")
def fmu_dir(built_fmus) -> Path:
    return next(iter(built_fmus.values())).parent


@pytest.fixture(scope="module")
def paper(fmu_dir):
    return load_assembly(PAPER, fmu_dir=fmu_dir).with_parameters(PARAMS)


@pytest.fixture(scope="module")
def archive(paper, tmp_path_factory) -> Path:
    return write_ssp(paper, tmp_path_factory.mktemp("ssp") / "paper.ssp")


@pytest.fixture()
def unpacked(archive, tmp_path) -> Path:
    """The archive unpacked into a folder whose SSD a test may edit."""
    folder = tmp_path / "unpacked"
    with zipfile.ZipFile(archive) as z:
        z.extractall(folder)
    return folder


def ssd_text(archive: Path) -> str:
    with zipfile.ZipFile(archive) as z:
        return z.read(SSD_NAME).decode("utf-8")


# -- what is written ----------------------------------------------------------------------


def test_archive_layout_and_determinism(paper, archive, tmp_path):
    with zipfile.ZipFile(archive) as z:
        names = z.namelist()
        assert names[0] == SSD_NAME
        assert sorted(names[1:]) == sorted(
            f"resources/{Path(c.fmu).name}" for c in paper.components)
        for comp in paper.components:
            data = z.read(f"resources/{Path(comp.fmu).name}")
            assert data == paper.fmu_path(comp.name).read_bytes()
    again = write_ssp(paper, tmp_path / "again.ssp")
    assert again.read_bytes() == archive.read_bytes()


def test_ssd_validates_against_the_ssp_1_0_schemas(archive):
    xmlschema = pytest.importorskip("xmlschema")
    resources = Path(pytest.importorskip("pyssp_standard").__file__).parent / "resources"
    ssd_schema = xmlschema.XMLSchema10(str(resources / "SystemStructureDescription.xsd"))
    ssv_schema = xmlschema.XMLSchema10(str(resources / "SystemStructureParameterValues.xsd"))
    text = ssd_text(archive)
    ssd_schema.validate(text)
    # inline parameter sets are lax content of ssd:ParameterValues: validate each one
    from xml.etree import ElementTree as ET

    sets = ET.fromstring(text).findall(".//ssv:ParameterSet", NS)
    assert len(sets) == 4
    for pset in sets:
        ssv_schema.validate(ET.tostring(pset, encoding="unicode"))


def test_ssd_content(archive):
    from xml.etree import ElementTree as ET

    root = ET.fromstring(ssd_text(archive))
    system = root.find("ssd:System", NS)
    comps = {c.get("name"): c for c in system.find("ssd:Elements", NS)}
    assert list(comps) == ["trajectory", "position", "attitude", "plant"]
    plant = comps["plant"]
    assert plant.get("source") == "resources/QuadrotorPlant.fmu"
    kinds = {c.get("name"): c.get("kind") for c in plant.find("ssd:Connectors", NS)}
    assert kinds["T"] == "input" and kinds["x"] == "output" and "m" not in kinds
    values = {p.get("name"): p[0] for p in plant.iterfind(".//ssv:Parameter", NS)}
    assert values["m"].tag.endswith("Real") and float(values["m"].get("value")) == 1.6
    assert values["seed"].tag.endswith("Integer") and values["seed"].get("value") == "7"
    ours = system.find("ssd:Annotations/ssc:Annotation[@type='org.quadfmu']/qf:Assembly", NS)
    assert ours.get("order") == "position attitude plant trajectory"
    assert ours.get("ordering") == "gauss-seidel" and float(ours.get("step")) == 1e-3
    units = {u.get("name"): u.find("ssc:BaseUnit", NS).attrib
             for u in root.find("ssd:Units", NS)}
    assert units["N.m"] == {"kg": "1", "m": "2", "s": "-2"}
    assert len(system.find("ssd:Connections", NS)) == 33


def test_unit_parser():
    assert dict(parse_unit("N.m.s2/rad2").exponents) == {"kg": 1, "m": 2, "rad": -2}
    assert dict(parse_unit("1/(kg.m2)").exponents) == {"kg": -1, "m": -2}
    assert parse_unit("1").exponents == ()
    assert parse_unit("furlong/fortnight") is None


# -- what is read back -----------------------------------------------------------------


def test_round_trip(paper, archive):
    back = load_assembly(archive)
    assert back.name == paper.name and back.description == paper.description
    assert back.experiment == paper.experiment
    assert back.connections == paper.connections
    assert back.record == paper.record
    for mine, theirs in zip(paper.components, back.components, strict=True):
        assert (mine.name, mine.role, mine.every) == (theirs.name, theirs.role, theirs.every)
        assert dict(mine.parameters) == dict(theirs.parameters)
        assert Path(theirs.fmu).name == Path(mine.fmu).name
    check_assembly(back)


def test_round_trip_keeps_record_every_and_jacobi(paper, tmp_path):
    variant = paper.with_record(["plant.x", "position.*"]).with_experiment(
        ordering="jacobi", step=2e-3, t_end=1.0)
    back = load_assembly(write_ssp(variant, tmp_path / "v.ssp"))
    assert back.record == ("plant.x", "position.*")
    assert back.experiment == variant.experiment


def test_ssp_run_equals_toml_run(paper, archive):
    mine = master.run(paper, t_end=0.3)
    theirs = master.run(archive, t_end=0.3)
    assert mine.dtype == theirs.dtype
    assert np.array_equal(mine.view(np.float64), theirs.view(np.float64), equal_nan=True)


def test_extraction_is_cached_by_content(archive, ssp_cache):
    a = read_ssp(archive)
    b = read_ssp(archive)
    assert a.fmu_dir == b.fmu_dir and Path(a.fmu_dir).is_relative_to(ssp_cache)


def test_cli_export_and_simulate(fmu_dir, tmp_path, ssp_cache):
    env = dict(os.environ, QUADFMU_CACHE=str(ssp_cache))
    out = tmp_path / "cli.ssp"
    cmd = [sys.executable, "-m", "orchestrator.cli"]
    proc = subprocess.run(cmd + ["export-ssp", "--fmu-dir", str(fmu_dir), "--out", str(out),
                                 "--set", "plant.m=1.6", "--t-end", "0.1"],
                          capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "gauss-seidel" in proc.stdout and out.is_file()
    assert load_assembly(out).component("plant").parameters["m"] == 1.6
    proc = subprocess.run(cmd + ["simulate", "--assembly", str(out), "--out",
                                 str(tmp_path / "sim")],
                          capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "sim" / "result.csv").is_file()


# -- other tools ---------------------------------------------------------------------------


def test_other_tools_read_our_archive(archive):
    from fmpy.ssp.ssd import read_ssd

    ssd = read_ssd(str(archive))
    assert sorted(c.name for c in ssd.system.elements) == sorted(
        ["trajectory", "position", "attitude", "plant"])
    assert len(ssd.system.connections) == 33
    from pyssp_standard.ssp import SSP

    with SSP(archive, mode="r") as ssp:
        structure = ssp.system_structure
        assert [e.name for e in structure.system.elements] == [
            "trajectory", "position", "attitude", "plant"]
        # every input connected but the plant's external disturbances (0 unless a
        # disturbance component drives them: docs/ports.md)
        unconnected = structure.check_connections(unconnected_inputs=True)
        assert sorted(unconnected) == sorted(
            f"Input connector has no inbound connections: plant.{n}"
            for n in ("Fd_x", "Fd_y", "Fd_z", "Md_x", "Md_y", "Md_z")), unconnected


def foreign_archive(paper, path: Path) -> Path:
    """The paper's diagram written by pyssp-standard: connectors only where connected,
    parameters in SSV files (one per component, one bound at system level with a prefix),
    no quadfmu annotation (so it runs Jacobi)."""
    from pyssp_standard.common_content_ssc import TypeReal
    from pyssp_standard.ssd import (
        Component,
        Connection,
        Connector,
        DefaultExperiment,
        ParameterBinding,
        System,
    )
    from pyssp_standard.ssp import SSP
    from pyssp_standard.ssv import SSV

    staging = path.parent / "staging"
    staging.mkdir()
    kinds: dict[str, dict[str, str]] = {c.name: {} for c in paper.components}
    for link in paper.links():
        kinds[link.source][link.output] = "output"
        kinds[link.target][link.input] = "input"
    checked = check_assembly(paper)
    with SSP(path, mode="w") as ssp:
        system = System(name="foreign")
        for comp in paper.components:
            info = checked.infos[comp.name]
            ssp.add_resource(paper.fmu_path(comp.name))
            ssv_path = staging / f"{comp.name}.ssv"
            with SSV(ssv_path, mode="w") as ssv:
                for name, value in comp.parameters.items():
                    var = info.variables[name]
                    if var.type == "Real":
                        ssv.add_parameter(name, "Real", value=float(value), unit=var.unit)
                    else:
                        ssv.add_parameter(name, "Integer", value=int(value))
            ssp.add_resource(ssv_path)
            element = Component()
            element.name = comp.name
            element.source = f"resources/{Path(comp.fmu).name}"
            element.connectors = [Connector(name=n, kind=k, type_=TypeReal(None))
                                  for n, k in kinds[comp.name].items()]
            binding = ParameterBinding(source=f"resources/{comp.name}.ssv")
            if comp.name == "plant":  # bound at system level instead: names get "plant."
                binding.prefix = "plant."
                system.parameter_bindings.append(binding)
            else:
                element.parameter_bindings = [binding]
            system.elements.append(element)
        for link in paper.links():
            system.connections.append(Connection(
                start_element=link.source, start_connector=link.output,
                end_element=link.target, end_connector=link.input))
        with ssp.system_structure as ssd:
            ssd.name, ssd.version, ssd.system = "foreign", "1.0", system
            experiment = DefaultExperiment()
            experiment.start_time, experiment.stop_time = 0.0, 0.3
            ssd.default_experiment = experiment
    return path


def test_archive_written_by_pyssp_standard_runs_jacobi(paper, tmp_path):
    archive = foreign_archive(paper, tmp_path / "foreign.ssp")
    theirs = load_assembly(archive)
    assert theirs.experiment.ordering == "jacobi" and theirs.experiment.t_end == 0.3
    assert theirs.experiment.step == 1e-3 and theirs.experiment.order == ()
    for comp in paper.components:
        assert dict(theirs.component(comp.name).parameters) == dict(comp.parameters)
    rec_theirs = master.run(theirs)
    rec_mine = master.run(paper, t_end=0.3, ordering="jacobi")
    assert np.array_equal(rec_mine.view(np.float64), rec_theirs.view(np.float64),
                          equal_nan=True)


# -- refusals ----------------------------------------------------------------------------

FIRST_CONNECTION = re.compile(r"<ssd:Connection ([^>]*?) />")
REFUSED = {
    "nested system": (
        ("<ssd:Elements>", '<ssd:Elements><ssd:System name="sub" />'), "<ssd:System>"),
    "linear transformation": (
        (FIRST_CONNECTION, r'<ssd:Connection \1><ssc:LinearTransformation factor="2" />'
                           r"</ssd:Connection>"), "<ssc:LinearTransformation>"),
    "parameter mapping": (
        ("</ssd:ParameterValues>",
         '</ssd:ParameterValues><ssd:ParameterMapping source="resources/m.ssm" />'),
        "<ssd:ParameterMapping>"),
    "connector type unlike the FMU's": (
        ('<ssd:Connector name="xd" kind="output">\n            <ssc:Real unit="m" />',
         '<ssd:Connector name="xd" kind="output"><ssc:Integer />'),
        "connector 'xd' is ssc:Integer, but Trajectory.fmu declares 'xd' Real"),
    "system connectors": (
        ('<ssd:Elements>', '<ssd:Connectors><ssd:Connector name="u" kind="input">'
                           '<ssc:Real /></ssd:Connector></ssd:Connectors><ssd:Elements>'),
        "system connectors"),
    "signal dictionaries": (
        ("</ssd:Connections>", '</ssd:Connections><ssd:SignalDictionaries>'
         '<ssd:SignalDictionary name="d" source="resources/d.ssb" /></ssd:SignalDictionaries>'),
        "<ssd:SignalDictionaries>"),
    "sub-ssp component": (
        ('type="application/x-fmu-sharedlibrary" source="resources/Trajectory.fmu"',
         'type="application/x-ssp-package" source="resources/Trajectory.fmu"'),
        "type 'application/x-ssp-package'"),
    "model exchange": (
        ('source="resources/Trajectory.fmu" implementation="CoSimulation"',
         'source="resources/Trajectory.fmu" implementation="ModelExchange"'),
        "implementation 'ModelExchange'"),
    "source outside the archive": (
        ('source="resources/Trajectory.fmu"', 'source="../Trajectory.fmu"'),
        "only relative paths inside the archive"),
    "remote source": (
        ('source="resources/Trajectory.fmu"', 'source="https://example.org/T.fmu"'),
        "only relative paths inside the archive"),
    "inout connector": (
        ('<ssd:Connector name="xd" kind="output">', '<ssd:Connector name="xd" kind="inout">'),
        "kind 'inout'"),
    "enumeration parameter": (
        ('<ssv:Integer value="3" />', '<ssv:Enumeration value="a" name="e" />'),
        "<ssv:Enumeration>"),
    "unit conversion": (
        ('<ssd:Connector name="T" kind="input">\n            <ssc:Real unit="N" />',
         '<ssd:Connector name="T" kind="input"><ssc:Real unit="kN" />'),
        "unit conversion 'N' -> 'kN'"),
    "connection to the system": (
        (FIRST_CONNECTION, lambda m: "<ssd:Connection " + m.group(1).replace(
            'startElement="trajectory" ', "") + " />"), "to or from the system itself"),
    "undeclared connector": (
        ('<ssd:Connector name="xd" kind="output">\n            <ssc:Real unit="m" />\n'
         '          </ssd:Connector>', ""), "declares no connector 'xd'"),
}


def edit_ssd(folder: Path, old, new) -> None:
    path = folder / SSD_NAME
    text = path.read_text()
    edited = old.sub(new, text, count=1) if isinstance(old, re.Pattern) else text.replace(
        old, new, 1)
    assert edited != text, f"the edit {old!r} did not apply"
    path.write_text(edited)


@pytest.mark.parametrize("case", sorted(REFUSED))
def test_refused_with_a_message_naming_the_element(unpacked, case):
    (old, new), expected = REFUSED[case]
    edit_ssd(unpacked, old, new)
    with pytest.raises(AssemblyError) as info:
        read_ssp(unpacked)
    assert expected in str(info.value), str(info.value)


def test_unknown_parameter_is_refused_with_the_closest_name(unpacked, tmp_path):
    edit_ssd(unpacked, '<ssv:Parameter name="seed">', '<ssv:Parameter name="sead">')
    archive = tmp_path / "bad.ssp"
    with zipfile.ZipFile(archive, "w") as z:
        for f in sorted(unpacked.rglob("*")):
            if f.is_file():
                z.write(f, f.relative_to(unpacked).as_posix())
    with pytest.raises(AssemblyError, match=r"no parameter 'sead'; did you mean 'seed'\?"):
        load_assembly(archive)


def test_reversed_connection_is_read_as_output_to_input(unpacked, archive):
    edit_ssd(unpacked, FIRST_CONNECTION, lambda m: "<ssd:Connection " + re.sub(
        r'startElement="(\w+)" startConnector="(\w+)" endElement="(\w+)" endConnector="(\w+)"',
        r'startElement="\3" startConnector="\4" endElement="\1" endConnector="\2"',
        m.group(1)) + " />")
    assert read_ssp(unpacked).connections == read_ssp(archive).connections


def test_not_a_zip_and_missing_ssd(tmp_path):
    bad = tmp_path / "bad.ssp"
    bad.write_bytes(b"not a zip")
    with pytest.raises(AssemblyError, match="not a zip file"):
        read_ssp(bad)
    empty = tmp_path / "empty.ssp"
    with zipfile.ZipFile(empty, "w") as z:
        z.writestr("resources/readme.txt", "nothing")
    with pytest.raises(AssemblyError, match="no SystemStructure.ssd"):
        read_ssp(empty)
    evil = tmp_path / "evil.ssp"
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr("../escape.txt", "x")
    evil.write_bytes(buf.getvalue())
    with pytest.raises(AssemblyError, match="points outside the archive"):
        read_ssp(evil)
    assert not (tmp_path.parent / "escape.txt").exists()
    shutil.rmtree(tmp_path / "unused", ignore_errors=True)
