"""The build: validation, model description content, determinism, committed FMUs current."""

from __future__ import annotations

import re
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from numpy.testing import assert_allclose

from orchestrator.fmubuild import build

REPO = Path(__file__).resolve().parents[2]
COMMITTED = REPO / "fmus"


def md_root(path: Path):
    with zipfile.ZipFile(path) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


def test_every_fmu_is_built(built_fmus):
    assert sorted(built_fmus) == sorted(s.name for s in build.available())
    assert len(built_fmus) == len(build.FMUS), "a declared FMU has no script"


def test_every_fmu_validates_clean(built_fmus):
    for name, path in built_fmus.items():
        assert build.validate(path) == [], name


def test_units_descriptions_and_model_structure(built_fmus):
    for name, path in built_fmus.items():
        root = md_root(path)
        units = {u.get("name") for u in root.find("UnitDefinitions")}
        svs = root.find("ModelVariables").findall("ScalarVariable")
        outputs = []
        for i, sv in enumerate(svs, start=1):
            assert sv.get("description"), f"{name}.{sv.get('name')} has no description"
            real = sv.find("Real")
            if real is not None:
                assert real.get("unit") in units, f"{name}.{sv.get('name')} has no unit"
            if sv.get("causality") == "output":
                outputs.append(str(i))
                assert sv.get("initial") == "calculated", f"{name}.{sv.get('name')}"
        ms = root.find("ModelStructure")
        for tag in ("Outputs", "InitialUnknowns"):
            unknowns = ms.find(tag).findall("Unknown")
            assert [u.get("index") for u in unknowns] == outputs, (name, tag)
            assert all(u.get("dependencies") == "" for u in unknowns), (name, tag)
        cs = root.find("CoSimulation")
        assert cs.get("canGetAndSetFMUstate") == "true" and cs.get("canSerializeFMUstate") == "true"


def test_same_sources_give_byte_identical_fmus(built_fmus, tmp_path):
    spec = build.FMUS[0]
    again = build.build_fmu(spec, tmp_path)
    assert again.read_bytes() == built_fmus[spec.name].read_bytes()


def test_committed_fmus_are_current(built_fmus):
    """fmus/ holds what `quadfmu build` makes from these sources (rebuild and commit if not)."""
    stale = []
    for name, path in built_fmus.items():
        committed = COMMITTED / f"{name}.fmu"
        if not committed.exists():
            stale.append(f"{name}.fmu is missing from fmus/")
        elif committed.read_bytes() != path.read_bytes():
            stale.append(f"fmus/{name}.fmu differs from a fresh build of the sources")
    assert not stale, "; ".join(stale) + ": run `quadfmu build` and commit fmus/"


GUARD_SCRIPT = r"""
import sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
ok = []
for path, name in ((sys.argv[1], "a"), (sys.argv[2], "b")):
    md = read_model_description(path)
    folder = extract(path)
    print("FOLDER", name, folder)
    f = FMU2Slave(guid=md.guid, unzipDirectory=folder,
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    try:
        f.instantiate(loggingOn=True)
    except Exception as e:
        print("INSTANTIATE FAILED", name, e)
        continue
    ok.append(name)
    f.freeInstance()
print("OK", ok)
"""


def test_fmu_refuses_to_start_beside_another_build(built_fmus, tmp_path):
    """Two FMUs bundling different builds in one process: the second refuses, with a message."""
    src = built_fmus["Trajectory"]
    other = tmp_path / "Other.fmu"
    with zipfile.ZipFile(src) as zi, zipfile.ZipFile(other, "w") as zo:
        for info in zi.infolist():
            data = zi.read(info)
            if info.filename == "resources/fmu_base/ports.py":
                data += b"\n# a different build\n"
            if info.filename == "resources/quadfmu_bundle.txt":
                data = b"0" * 64 + b"\n"
            zo.writestr(info, data)
    script = tmp_path / "guard.py"
    script.write_text(GUARD_SCRIPT)
    proc = subprocess.run([sys.executable, str(script), str(built_fmus["QuadrotorPlant"]),
                           str(other)], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out
    assert "OK ['a']" in out, out
    assert "refusing to start" in out, out
    # the message names both folders: the one loaded from, and the refused FMU's
    folders = dict(line.split()[1:] for line in out.splitlines() if line.startswith("FOLDER"))
    refusal = next(line for line in out.splitlines() if "refusing to start" in line)
    assert f"{folders['a']}/resources" in refusal and f"{folders['b']}/resources" in refusal, out


INFO_SECTION = re.compile(r"(Inputs|Outputs|Parameters|Other start values \(initial exact/approx\))"
                          r" \((\d+)\):")
FEEDTHROUGH = re.compile(r"\s*\[(no feedthrough|feedthrough from [^\]]+)\]$")


def parse_info(text: str) -> dict[str, dict[str, tuple]]:
    """Read ``quadfmu info`` text back: {section: {name: (type, unit, default, description)}}.

    A row is ``name type unit default description`` (outputs have no default: None, and
    end with their direct feedthrough in brackets, kept apart under "Feedthrough"); each
    section's heading count must equal its number of rows.
    """
    sections: dict[str, dict[str, tuple]] = {}
    feedthrough: dict[str, str] = {}
    counts = {}
    section = None
    for line in text.splitlines():
        heading = INFO_SECTION.fullmatch(line)
        if heading:
            section = heading[1]
            sections[section], counts[section] = {}, int(heading[2])
        elif section is not None and line.strip():
            assert line.startswith("  "), line
            fields = line.split()
            name, kind, unit = fields[:3]
            if section == "Outputs":
                default, desc = None, fields[3:]
                joined = " ".join(desc)
                ft = FEEDTHROUGH.search(joined)
                assert ft, f"output {name}: no feedthrough annotation in {line!r}"
                feedthrough[name] = ft[1]
                desc = joined[: ft.start()].split()
            else:
                default, desc = fields[3], fields[4:]
            assert name not in sections[section], f"{name} listed twice"
            sections[section][name] = (kind, unit, default, " ".join(desc))
    assert {k: len(v) for k, v in sections.items()} == counts
    sections["Feedthrough"] = feedthrough
    return sections


def assert_info_matches_model_description(text: str, path: Path) -> dict:
    """Every input, output and parameter of the FMU, in declaration order, with its
    type, unit ("-" for a unitless non-Real), start value and description."""
    from fmpy import read_model_description

    info = parse_info(text)
    md = read_model_description(str(path), validate=False)
    for section, causality in (("Inputs", "input"), ("Outputs", "output"),
                               ("Parameters", "parameter")):
        expected = {
            v.name: (v.type, v.unit or "-", None if causality == "output" else str(v.start),
                     " ".join(v.description.split()))
            for v in md.modelVariables if v.causality == causality
        }
        assert list(info[section]) == list(expected), section
        assert info[section] == expected, section
    # our FMUs declare no direct feedthrough (dependencies=""), and info says so
    assert set(info["Feedthrough"].values()) == {"no feedthrough"}
    assert list(info["Feedthrough"]) == list(info["Outputs"])
    return info


def test_info_lists_ports_units_and_defaults():
    from orchestrator.cosim.info import describe
    from plant_fmu.dynamics import PlantParams, QuadrotorPlantLaw

    path = COMMITTED / "QuadrotorPlant.fmu"
    text = describe(path)
    assert text.splitlines()[0].startswith("QuadrotorPlant  (QuadrotorPlant.fmu, FMI 2.0, ")
    info = assert_info_matches_model_description(text, path)
    # what the plant's own sources say, independently of the model description
    p = PlantParams()
    assert list(info["Inputs"]) == ["T", "Mx", "My", "Mz",
                                    "Fd_x", "Fd_y", "Fd_z", "Md_x", "Md_y", "Md_z"]
    assert list(info["Outputs"]) == list(QuadrotorPlantLaw.OUTPUTS)
    kind, unit, default, desc = info["Inputs"]["T"]
    assert (kind, unit) == ("Real", "N") and desc.startswith("Commanded total thrust")
    assert_allclose(float(default), p.m * p.g, rtol=1e-12)  # hover thrust
    assert info["Inputs"]["Mx"][:3] == ("Real", "N.m", "0")
    assert info["Inputs"]["Fd_z"][:3] == ("Real", "N", "0")
    assert info["Inputs"]["Md_x"][:3] == ("Real", "N.m", "0")
    assert info["Outputs"]["z"][:3] == ("Real", "m", None)
    assert info["Outputs"]["saturated"][:2] == ("Real", "1")
    for name, unit in (("m", "kg"), ("w_max", "rad/s"), ("g", "m/s2"), ("Jz", "kg.m2")):
        kind, got_unit, default, _ = info["Parameters"][name]
        assert (kind, got_unit) == ("Real", unit), name
        assert_allclose(float(default), getattr(p, name), rtol=1e-12, err_msg=name)
    assert info["Parameters"]["n_substeps"][:3] == ("Integer", "-", str(p.n_substeps))


BUILD_AFTER_FLIGHT = r"""
import sys
from pathlib import Path
import fmpy
fmpy.simulate_fmu(sys.argv[1], stop_time=0.01, output_interval=1e-3)  # brings its pythonfmu
from orchestrator.fmubuild import build
try:
    build.build_fmu(build.FMUS[1], Path(sys.argv[2]))
except RuntimeError as e:
    print("REFUSED", e)
"""


def test_a_build_after_a_flight_in_one_process_is_refused_with_the_reason(built_fmus,
                                                                         tmp_path):
    """The flown FMU's bundled pythonfmu (no binaries) is in sys.modules: the build says so
    instead of packing FMUs without binaries (it ended in a KeyError in repack)."""
    proc = subprocess.run([sys.executable, "-c", BUILD_AFTER_FLIGHT,
                           str(built_fmus["PositionPID"]), str(tmp_path)],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out
    assert "REFUSED pythonfmu in this process was imported from" in out, out
    assert "has no binaries" in out and "build in a fresh process" in out, out
