"""Build the issue-11 test FMUs (helper for the tests, not an FMU).

:func:`build_t11_fmus` builds, once per process, into one folder:

* with pythonfmu, then post-processing ``modelDescription.xml``: ``QfT11Types`` (its
  ``p_enum``, ``u_enum``, ``y_enum`` become an Enumeration ``Mode`` with items 1, 2, 3),
  ``QfT11Feed`` (``y`` depends on ``u``), ``QfT11FeedNoDeps`` (the same FMU under another
  model name, ModelStructure as pythonfmu writes it: no ``dependencies``),
  ``QfT11State`` (``der(x)`` depends on ``u``) and ``QfT11Stop``; every output not named
  in :data:`DEPENDENCIES` is declared ``dependencies=""``;
* with the machine's C compiler and fmpy's FMI 2.0 headers: ``QfT11CStatus``
  (``qf_t11_cstatus.c``), whose doStep returns fmi2Warning and fmi2Error.
"""

from __future__ import annotations

import atexit
import os
import shutil
import subprocess
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

HERE = Path(__file__).resolve().parent

#: Script stem -> {output: inputs it depends on}; None: keep pythonfmu's ModelStructure.
DEPENDENCIES: dict[str, dict[str, tuple[str, ...]] | None] = {
    "qf_t11_types": {},
    "qf_t11_feed": {"y": ("u",)},
    "qf_t11_feednodeps": None,
    "qf_t11_state": {"der(x)": ("u",)},
    "qf_t11_stop": {},
}
#: Integer variables turned into the Enumeration ``Mode`` (items a=1, b=2, c=3).
ENUMERATIONS = {"qf_t11_types": ("p_enum", "u_enum", "y_enum")}

_built: dict[str, Path] = {}


def _rewrite(fmu: Path, edit) -> None:
    with zipfile.ZipFile(fmu) as archive:
        entries = [(info, archive.read(info.filename)) for info in archive.infolist()]
    tmp = fmu.with_suffix(".tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as archive:
        for info, data in entries:
            if info.filename == "modelDescription.xml":
                data = edit(data)
            archive.writestr(info, data)
    tmp.replace(fmu)


def post_process(xml: bytes, deps: dict[str, tuple[str, ...]] | None,
                 enums: tuple[str, ...] = ()) -> bytes:
    """Declare output dependencies and turn Integer variables into an Enumeration."""
    root = ET.fromstring(xml)
    variables = root.findall("ModelVariables/ScalarVariable")
    index = {sv.get("name"): i for i, sv in enumerate(variables, start=1)}
    if deps is not None:
        for unknown in root.findall("ModelStructure/Outputs/Unknown"):
            name = variables[int(unknown.get("index")) - 1].get("name")
            unknown.set("dependencies", " ".join(str(index[i]) for i in deps.get(name, ())))
            unknown.set("dependenciesKind", " ".join("dependent" for _ in deps.get(name, ())))
            if not deps.get(name):
                del unknown.attrib["dependenciesKind"]
    if enums:
        types = ET.Element("TypeDefinitions")
        simple = ET.SubElement(types, "SimpleType", name="Mode")
        enum = ET.SubElement(simple, "Enumeration")
        for value, item in enumerate(("a", "b", "c"), start=1):
            ET.SubElement(enum, "Item", name=item, value=str(value))
        position = list(root).index(root.find("ModelVariables"))
        for tag in ("LogCategories", "DefaultExperiment"):
            found = root.find(tag)
            if found is not None:
                position = min(position, list(root).index(found))
        root.insert(position, types)
        for sv in variables:
            if sv.get("name") in enums:
                integer = sv.find("Integer")
                integer.tag = "Enumeration"
                integer.set("declaredType", "Mode")
    return ET.tostring(root, encoding="utf-8", xml_declaration=True)


def _build_python(stem: str, dest: Path, scratch: Path) -> Path:
    from pythonfmu.builder import FmuBuilder

    script = HERE / f"{stem}.py"
    if stem == "qf_t11_feednodeps":  # the feedthrough FMU under another model name
        script = scratch / f"{stem}.py"
        script.write_text((HERE / "qf_t11_feed.py").read_text().replace(
            "class QfT11Feed(", "class QfT11FeedNoDeps("))
    path = Path(FmuBuilder.build_FMU(script, dest=dest))
    _rewrite(path, lambda xml: post_process(xml, DEPENDENCIES[stem], ENUMERATIONS.get(stem, ())))
    return path


_C_MODEL = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="QfT11CStatus"
  guid="{5f0e1d2c-11aa-4b6b-9c1e-0000000000b1}" variableNamingConvention="flat">
  <CoSimulation modelIdentifier="QfT11CStatus" canHandleVariableCommunicationStepSize="true"/>
  <ModelVariables>
    <ScalarVariable name="u" valueReference="0" causality="input">
      <Real start="0"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="1" causality="output" initial="calculated">
      <Real/></ScalarVariable>
    <ScalarVariable name="warn_every" valueReference="2" causality="parameter"
      variability="fixed"><Integer start="0"/></ScalarVariable>
    <ScalarVariable name="error_at" valueReference="3" causality="parameter"
      variability="fixed"><Real start="-1"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="2" dependencies=""/></Outputs>
    <InitialUnknowns><Unknown index="2" dependencies=""/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""


def _build_c(dest: Path, scratch: Path) -> Path:
    import fmpy

    headers = Path(fmpy.__file__).parent / "c-code"
    library = scratch / "QfT11CStatus.so"
    compiler = os.environ.get("CC", "cc")
    subprocess.run([compiler, "-shared", "-fPIC", "-O1", f"-I{headers}",
                    str(HERE / "qf_t11_cstatus.c"), "-o", str(library)], check=True)
    path = dest / "QfT11CStatus.fmu"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("modelDescription.xml", _C_MODEL)
        archive.write(library, "binaries/linux64/QfT11CStatus.so")
    return path


def build_t11_fmus(dest: Path | None = None) -> dict[str, Path]:
    """Build the issue-11 test FMUs (once per process): {"types", "feed", "feednodeps",
    "state", "stop", "cstatus"} -> path."""
    if not _built:
        if dest is None:
            dest = Path(tempfile.mkdtemp(prefix="quadfmu_t11_fmus_"))
            atexit.register(shutil.rmtree, dest, True)
        dest = Path(dest)
        dest.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(prefix="quadfmu_t11_src_") as scratch:
            for stem in DEPENDENCIES:
                _built[stem.removeprefix("qf_t11_")] = _build_python(stem, dest, Path(scratch))
            _built["cstatus"] = _build_c(dest, Path(scratch))
    return dict(_built)
