"""Writing an assembly as an SSP 1.0 archive (docs/ssp.md).

:func:`write_ssp` writes an :class:`~orchestrator.cosim.system.model.Assembly` as an SSP
1.0 archive: ``SystemStructure.ssd`` (one flat system: components with their input and
output connectors, the connections, one inline parameter binding per component, the units
of the connectors, the default experiment) and the FMUs under ``resources/``. What SSP 1.0
has no element for is kept in ``org.quadfmu`` annotations: the base step, the ordering and
the Gauss-Seidel order, the record patterns (system level), and each component's role,
``every`` and ``feedthrough`` (component level). The archive is deterministic: the same
assembly and FMUs give the same bytes.

The SSD is written with :mod:`xml.etree.ElementTree` rather than pyssp-standard: the
output is byte-stable (pyssp-standard stamps the generation time and zips with the current
time). pyssp-standard's SSP 1.0 schemas validate what is written
(tests/exchange/test_ssp.py).
"""

from __future__ import annotations

import os
import zipfile
from collections.abc import Mapping
from pathlib import Path
from xml.etree import ElementTree as ET

from orchestrator.cosim.files import atomic_write_with
from orchestrator.cosim.system.checks import check_assembly
from orchestrator.cosim.system.errors import AssemblyError
from orchestrator.cosim.system.model import Assembly
from orchestrator.cosim.system.ssp_format import (
    ANNOTATION_TYPE,
    FMU_MIME,
    SSD_NAME,
    qname,
    ssp_type,
)
from orchestrator.cosim.system.units import Unit, parse_unit

__all__ = ["dumps_ssd", "write_ssp"]

_ZIP_TIME = (1980, 1, 1, 0, 0, 0)


def _format_value(value: object, type_: str) -> str:
    if type_ == "Real":
        return repr(float(value))
    if type_ == "Integer":
        return str(int(value))
    if type_ == "Boolean":
        return "true" if value else "false"
    return str(value)


def _annotation(parent: ET.Element, prefix: str, local: str, attrib: Mapping[str, str]):
    annotations = ET.SubElement(parent, qname(prefix, "Annotations"))
    annotation = ET.SubElement(annotations, qname("ssc", "Annotation"), type=ANNOTATION_TYPE)
    return ET.SubElement(annotation, qname("qf", local), dict(attrib))


def _resource_names(assembly: Assembly) -> dict[str, str]:
    """Component name -> archive path of its FMU (``resources/<file name>``)."""
    by_name: dict[str, Path] = {}
    out = {}
    for comp in assembly.components:
        path = assembly.fmu_path(comp.name)
        other = by_name.setdefault(path.name, path)
        if other != path and other.read_bytes() != path.read_bytes():
            raise AssemblyError(
                f"component {comp.name!r}: two different FMU files are called {path.name!r} "
                f"({other} and {path}); an SSP keeps them side by side in resources/"
            )
        out[comp.name] = f"resources/{path.name}"
    return out


def dumps_ssd(assembly: Assembly) -> bytes:
    """The ``SystemStructure.ssd`` of an assembly (UTF-8 bytes).

    Parameters
    ----------
    assembly : Assembly
        Checked against its FMUs here (parameter types come from the model descriptions).

    Returns
    -------
    bytes

    Raises
    ------
    AssemblyError
    """
    checked = check_assembly(assembly)
    exp = assembly.experiment
    sources = _resource_names(assembly)
    root = ET.Element(qname("ssd", "SystemStructureDescription"), {
        "version": "1.0", "name": assembly.name, "generationTool": "quadfmu",
    })
    system = ET.SubElement(root, qname("ssd", "System"), {"name": assembly.name})
    if assembly.description:
        system.set("description", assembly.description)
    elements = ET.SubElement(system, qname("ssd", "Elements"))
    units: dict[str, Unit] = {}
    for comp in assembly.components:
        info = checked.infos[comp.name]
        attrib = {"name": comp.name}
        if comp.description:
            attrib["description"] = comp.description
        attrib.update(type=FMU_MIME, source=sources[comp.name],
                      implementation="CoSimulation")
        element = ET.SubElement(elements, qname("ssd", "Component"), attrib)
        connectors = ET.SubElement(element, qname("ssd", "Connectors"))
        for var in info.variables.values():
            if var.causality not in ("input", "output"):
                continue
            conn = ET.SubElement(connectors, qname("ssd", "Connector"),
                                 {"name": var.name, "kind": var.causality})
            typed = ET.SubElement(conn, qname("ssc", ssp_type(var.type)))
            unit = parse_unit(var.unit) if var.unit and var.type == "Real" else None
            if unit is not None:
                typed.set("unit", unit.name)
                units[unit.name] = unit
        if not len(connectors):
            element.remove(connectors)
        params = checked.parameters[comp.name]
        if params:
            bindings = ET.SubElement(element, qname("ssd", "ParameterBindings"))
            binding = ET.SubElement(bindings, qname("ssd", "ParameterBinding"))
            values = ET.SubElement(binding, qname("ssd", "ParameterValues"))
            pset = ET.SubElement(values, qname("ssv", "ParameterSet"),
                                 {"version": "1.0", "name": comp.name})
            plist = ET.SubElement(pset, qname("ssv", "Parameters"))
            for pname, value in params.items():
                type_ = ssp_type(info.variables[pname].type)
                par = ET.SubElement(plist, qname("ssv", "Parameter"), {"name": pname})
                ET.SubElement(par, qname("ssv", type_), {"value": _format_value(value, type_)})
        attrib = {"every": str(comp.every),
                  "feedthrough": "true" if comp.feedthrough else "false"}
        if comp.role:
            attrib["role"] = comp.role
        _annotation(element, "ssd", "Component", attrib)
    connections = ET.SubElement(system, qname("ssd", "Connections"))
    for link in assembly.links():
        ET.SubElement(connections, qname("ssd", "Connection"), {
            "startElement": link.source, "startConnector": link.output,
            "endElement": link.target, "endConnector": link.input,
        })
    if not len(connections):
        system.remove(connections)
    attrib = {"step": repr(float(exp.step)), "ordering": exp.ordering}
    if exp.order:
        attrib["order"] = " ".join(exp.order)
    info_elem = _annotation(system, "ssd", "Assembly", attrib)
    for pattern in assembly.record or ():
        ET.SubElement(info_elem, qname("qf", "Record"), {"signals": pattern})
    if assembly.record is not None and not assembly.record:
        info_elem.set("record", "none")
    if units:
        units_elem = ET.SubElement(root, qname("ssd", "Units"))
        for name in sorted(units):
            unit_elem = ET.SubElement(units_elem, qname("ssc", "Unit"), {"name": name})
            ET.SubElement(unit_elem, qname("ssc", "BaseUnit"),
                          {b: str(e) for b, e in units[name].exponents})
    ET.SubElement(root, qname("ssd", "DefaultExperiment"), {
        "startTime": repr(float(exp.t_start)), "stopTime": repr(float(checked.t_end)),
    })
    ET.indent(root, space="  ")
    text = ET.tostring(root, encoding="unicode")
    return ('<?xml version="1.0" encoding="UTF-8"?>\n' + text + "\n").encode("utf-8")


def _zip_entry(archive: zipfile.ZipFile, name: str, data: bytes, compress: bool) -> None:
    entry = zipfile.ZipInfo(name, date_time=_ZIP_TIME)
    entry.compress_type = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    entry.external_attr = 0o644 << 16
    archive.writestr(entry, data)


def write_ssp(assembly: Assembly, path: str | os.PathLike) -> Path:
    """Write an assembly and its FMUs as an SSP 1.0 archive, atomically.

    Parameters
    ----------
    assembly : Assembly
    path : str or PathLike
        The ``.ssp`` file to write (replaced if it exists).

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    AssemblyError
        If the assembly does not check against its FMUs.
    """
    path = Path(path)
    ssd = dumps_ssd(assembly)
    files: dict[str, Path] = {}
    for comp in assembly.components:
        files.setdefault(f"resources/{assembly.fmu_path(comp.name).name}",
                         assembly.fmu_path(comp.name))

    def write(handle) -> None:
        with zipfile.ZipFile(handle, "w") as archive:
            _zip_entry(archive, SSD_NAME, ssd, compress=True)
            for name in sorted(files):
                _zip_entry(archive, name, files[name].read_bytes(), compress=False)

    atomic_write_with(path, write)
    return path
