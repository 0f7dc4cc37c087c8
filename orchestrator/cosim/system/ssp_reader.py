"""Reading an SSP 1.0 archive (ours or another tool's) into an assembly (docs/ssp.md).

:func:`read_ssp` reads an archive into an :class:`~orchestrator.cosim.system.model.Assembly`
(extracted once into the cache, :mod:`.ssp_cache`), and :func:`load_ssp` is what
:func:`orchestrator.cosim.system.load.load_assembly` calls for a path ending in ``.ssp``.
The supported subset is documented in ``docs/ssp.md``; anything outside it is refused with
an :class:`~orchestrator.cosim.system.errors.AssemblyError` that names the element (the
reader sees every element, so that it can refuse the unsupported ones). Without our
annotation an archive runs Jacobi (docs/timing.md, Jacobi ordering) with h = 1 ms unless
the libcosim (OSP) ``FixedStepAlgorithm`` annotation gives a step; a missing ``stopTime``
means ``startTime + 1 s`` (as in ``fmpy.ssp``).
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from urllib.parse import unquote, urlparse
from xml.etree import ElementTree as ET

from orchestrator.cosim.description.archive import LIMITS, ArchiveError, check_xml
from orchestrator.cosim.description.archive import limits as archive_limits
from orchestrator.cosim.description.model import FMUFormatError, FMUInfo, fmu_info
from orchestrator.cosim.system.checks import check_assembly
from orchestrator.cosim.system.errors import AssemblyError
from orchestrator.cosim.system.model import (
    COMPONENT_NAME,
    Assembly,
    Component,
    Connection,
    Experiment,
)
from orchestrator.cosim.system.ssp_cache import extract, forget
from orchestrator.cosim.system.ssp_format import (
    ANNOTATION_TYPE,
    FMU_MIME,
    NS,
    OSP_ANNOTATION_TYPE,
    PARAMETER_SET_MIME,
    SSD_NAME,
    SSV_TYPES,
    qname,
    ssp_type,
    tag_label,
)

__all__ = ["DEFAULT_DURATION", "DEFAULT_STEP", "load_ssp", "read_ssp"]

#: Base step used when an archive names none (the default h of docs/timing.md, Communication
#: points), s.
DEFAULT_STEP = 1e-3
#: Stop time used when DefaultExperiment has none: startTime + this, s (as fmpy.ssp).
DEFAULT_DURATION = 1.0


@dataclass(frozen=True)
class _Connector:
    name: str
    kind: str
    type: str | None
    unit: str | None


class _Reader:
    """One pass over an SSD, refusing what is outside the supported subset."""

    def __init__(self, ssd_path: Path, archive: Path):
        self.ssd_path = ssd_path
        self.base = ssd_path.parent
        self.archive = archive

    def refuse(self, where: str, what: str) -> AssemblyError:
        return AssemblyError(f"{self.archive}: {where}: {what} (not in the supported SSP "
                             "subset, docs/ssp.md)")

    # -- helpers ---------------------------------------------------------------------

    def children(self, elem: ET.Element, where: str, handled: Iterable[str],
                 ignored: Iterable[str] = ()) -> dict[str, list[ET.Element]]:
        """Child elements by ``prefix:local``; anything neither handled nor ignored is refused."""
        handled, ignored = set(handled), set(ignored)
        out: dict[str, list[ET.Element]] = {h: [] for h in handled}
        for child in elem:
            if not isinstance(child.tag, str):  # comments, processing instructions
                continue
            label = tag_label(child.tag)
            if label in handled:
                out[label].append(child)
            elif label not in ignored:
                raise self.refuse(where, f"element <{label}>")
        return out

    def local_file(self, uri: str, where: str) -> Path:
        """A relative URI inside the archive, as a path."""
        parsed = urlparse(uri)
        if parsed.scheme or parsed.netloc or parsed.fragment or parsed.query:
            raise self.refuse(where, f"source {uri!r} (only relative paths inside the archive)")
        rel = PurePosixPath(unquote(parsed.path))
        if rel.is_absolute() or ".." in rel.parts:
            raise self.refuse(where, f"source {uri!r} (only relative paths inside the archive)")
        path = self.base / Path(*rel.parts)
        if not path.is_file():
            raise AssemblyError(f"{self.archive}: {where}: source {uri!r} is not in the archive")
        return path

    @staticmethod
    def annotations(elem: ET.Element | None, local: str) -> ET.Element | None:
        """Our ``qf:<local>`` element in an ``Annotations`` child, if any."""
        if elem is None:
            return None
        for annotation in elem.findall("ssc:Annotation", NS):
            if annotation.get("type") == ANNOTATION_TYPE:
                found = annotation.find(f"qf:{local}", NS)
                if found is not None:
                    return found
        return None

    @staticmethod
    def osp_step(elem: ET.Element | None) -> float | None:
        """libcosim's ``osp:FixedStepAlgorithm baseStepSize`` in an Annotations element."""
        if elem is None:
            return None
        for annotation in elem.findall("ssc:Annotation", NS):
            if annotation.get("type") != OSP_ANNOTATION_TYPE:
                continue
            for node in annotation.iter():
                if isinstance(node.tag, str) and node.tag.endswith("FixedStepAlgorithm"):
                    value = node.get("baseStepSize")
                    if value is not None:
                        return float(value)
        return None

    # -- parameter sets --------------------------------------------------------------

    def parameter_set(self, pset: ET.Element, where: str) -> list[tuple[str, str, object, str]]:
        """(name, type, value, unit) of an ssv:ParameterSet."""
        if pset.tag != qname("ssv", "ParameterSet"):
            raise self.refuse(where, f"element <{tag_label(pset.tag)}> (expected ssv:ParameterSet)")
        where = f"{where} ssv:ParameterSet {pset.get('name', '')!r}"
        parts = self.children(pset, where, ("ssv:Parameters",),
                              ("ssv:Enumerations", "ssv:Units", "ssv:Annotations"))
        out = []
        for plist in parts["ssv:Parameters"]:
            for par in self.children(plist, where, ("ssv:Parameter",))["ssv:Parameter"]:
                name = par.get("name", "")
                kids = [c for c in par if isinstance(c.tag, str)
                        and c.tag != qname("ssv", "Annotations")]
                if len(kids) != 1:
                    raise self.refuse(f"{where} parameter {name!r}", "expected one value element")
                type_ = tag_label(kids[0].tag).partition(":")[2]
                if kids[0].tag != qname("ssv", type_) or type_ not in SSV_TYPES:
                    raise self.refuse(f"{where} parameter {name!r}",
                                      f"element <{tag_label(kids[0].tag)}>")
                text = kids[0].get("value")
                if text is None:
                    raise AssemblyError(f"{self.archive}: {where}: parameter {name!r} has no value")
                try:
                    value = _parse_value(text, type_)
                except ValueError:
                    raise AssemblyError(
                        f"{self.archive}: {where}: parameter {name!r}: {text!r} is not a {type_}"
                    ) from None
                out.append((name, type_, value, kids[0].get("unit")))
        return out

    def bindings(self, elem: ET.Element | None, where: str) -> list[tuple[str, str, object, str]]:
        """Parameters of an ssd:ParameterBindings element, prefixes applied, in order."""
        if elem is None:
            return []
        out = []
        found = self.children(elem, where, ("ssd:ParameterBinding",))["ssd:ParameterBinding"]
        for i, binding in enumerate(found, start=1):
            here = f"{where} ssd:ParameterBinding #{i}"
            mime = binding.get("type", PARAMETER_SET_MIME)
            if mime != PARAMETER_SET_MIME:
                raise self.refuse(here, f"type {mime!r}")
            if binding.get("sourceBase", "SSD") != "SSD":
                raise self.refuse(here, "sourceBase='component'")
            parts = self.children(binding, here, ("ssd:ParameterValues",),
                                  ("ssd:Annotations",))
            if binding.find("ssd:ParameterMapping", NS) is not None:
                raise self.refuse(here, "element <ssd:ParameterMapping>")
            prefix = binding.get("prefix", "")
            source = binding.get("source")
            sets = []
            if source:
                path = self.local_file(source, here)
                try:
                    sets.append(ET.fromstring(self.xml(path, source)))
                except ET.ParseError as exc:
                    raise AssemblyError(
                        f"{self.archive}: {source}: not valid XML ({exc})") from None
                here = f"{here} ({source})"
            for values in parts["ssd:ParameterValues"]:
                sets.extend(c for c in values if isinstance(c.tag, str))
            for pset in sets:
                out += [(prefix + n, t, v, u) for n, t, v, u in self.parameter_set(pset, here)]
        return out

    # -- components ------------------------------------------------------------------

    def connectors(self, elem: ET.Element | None, where: str) -> dict[str, _Connector]:
        out: dict[str, _Connector] = {}
        if elem is None:
            return out
        for conn in self.children(elem, where, ("ssd:Connector",))["ssd:Connector"]:
            name, kind = conn.get("name", ""), conn.get("kind", "")
            here = f"{where} connector {name!r}"
            if kind not in ("input", "output", "parameter"):
                raise self.refuse(here, f"kind {kind!r}")
            types = [c for c in conn if isinstance(c.tag, str) and c.tag in
                     {qname("ssc", t) for t in (*SSV_TYPES, "Enumeration", "Binary")}]
            self.children(conn, here, (), (*(f"ssc:{t}" for t in SSV_TYPES), "ssc:Enumeration",
                                           "ssc:Binary", "ssd:ConnectorGeometry",
                                           "ssd:Annotations"))
            type_ = tag_label(types[0].tag).partition(":")[2] if types else None
            if type_ == "Binary" or (kind == "parameter" and type_ == "Enumeration"):
                raise self.refuse(here, f"type ssc:{type_}")
            unit = types[0].get("unit") if types else None
            out[name] = _Connector(name, kind, type_, unit)
        return out

    def component(self, elem: ET.Element) -> tuple[Component, list, dict[str, _Connector]]:
        name = elem.get("name", "")
        where = f"ssd:Component {name!r}"
        if not COMPONENT_NAME.fullmatch(name):
            raise self.refuse(where, "a component name is letters, digits and '_'")
        mime = elem.get("type", FMU_MIME)
        if mime != FMU_MIME:
            raise self.refuse(where, f"type {mime!r} (only FMUs, {FMU_MIME})")
        implementation = elem.get("implementation", "any")
        if implementation not in ("any", "CoSimulation"):
            raise self.refuse(where, f"implementation {implementation!r} (co-simulation only)")
        source = elem.get("source")
        if not source:
            raise AssemblyError(f"{self.archive}: {where} has no source")
        fmu = self.local_file(source, where)
        parts = self.children(elem, where,
                              ("ssd:Connectors", "ssd:ParameterBindings", "ssd:Annotations"),
                              ("ssd:ElementGeometry",))
        connectors = self.connectors(next(iter(parts["ssd:Connectors"]), None), where)
        params = self.bindings(next(iter(parts["ssd:ParameterBindings"]), None), where)
        ours = self.annotations(next(iter(parts["ssd:Annotations"]), None), "Component")
        role, every, feedthrough = "", 1, True
        if ours is not None:
            role = ours.get("role", "")
            try:
                every = int(ours.get("every", "1"))
            except ValueError:
                every = 0
            if every < 1:
                raise AssemblyError(f"{self.archive}: {where}: every = "
                                    f"{ours.get('every')!r}: 'every' must be an integer "
                                    ">= 1") from None
            flag = ours.get("feedthrough", "true")
            if flag not in ("true", "false"):
                raise AssemblyError(f"{self.archive}: {where}: feedthrough = {flag!r}: "
                                    "'feedthrough' must be 'true' or 'false'")
            feedthrough = flag == "true"
        comp = Component(name, str(fmu.relative_to(self.base).as_posix()), role, every,
                         {}, elem.get("description", ""), feedthrough)
        return comp, params, connectors

    # -- the document ----------------------------------------------------------------

    def xml(self, path: Path, name: str) -> bytes:
        """An XML file of the archive: within the XML limit, UTF-8 (SSP 1.0 requires it),
        no entity and no external DTD (:func:`orchestrator.cosim.description.archive.check_xml`)."""
        lim = archive_limits()
        try:
            if path.stat().st_size > lim.xml:
                raise ArchiveError(
                    f"{self.archive}: {name} is {path.stat().st_size} bytes, more than the "
                    f"limit of {lim.xml} ({LIMITS['xml'].variable})")
            data = path.read_bytes()
            check_xml(data, f"{self.archive}: {name}", "SSP 1.0")
        except ArchiveError as exc:
            raise AssemblyError(str(exc)) from None
        return data

    def read(self) -> Assembly:
        try:
            root = ET.fromstring(self.xml(self.ssd_path, SSD_NAME))
        except ET.ParseError as exc:
            raise AssemblyError(f"{self.archive}: {SSD_NAME}: not valid XML ({exc})") from None
        if root.tag != qname("ssd", "SystemStructureDescription"):
            raise self.refuse(SSD_NAME, f"root element <{tag_label(root.tag)}> (SSP 1.0 expected)")
        top = self.children(root, SSD_NAME, ("ssd:System", "ssd:DefaultExperiment",
                                             "ssd:Annotations"),
                            ("ssd:Units", "ssd:Enumerations"))
        if len(top["ssd:System"]) != 1:
            raise AssemblyError(f"{self.archive}: {SSD_NAME} has {len(top['ssd:System'])} "
                                "ssd:System elements (one expected)")
        system = top["ssd:System"][0]
        sys_name = system.get("name") or root.get("name") or self.archive.stem
        where = f"ssd:System {sys_name!r}"
        parts = self.children(
            system, where,
            ("ssd:Connectors", "ssd:Elements", "ssd:Connections", "ssd:ParameterBindings",
             "ssd:Annotations", "ssd:SignalDictionaries"),
            ("ssd:ElementGeometry", "ssd:SystemGeometry", "ssd:GraphicalElements"),
        )
        for conns in parts["ssd:Connectors"]:
            if len(conns):
                raise self.refuse(where, "system connectors (ssd:Connectors of the system)")
        if parts["ssd:SignalDictionaries"]:
            raise self.refuse(where, "element <ssd:SignalDictionaries>")

        components: list[Component] = []
        all_params: dict[str, dict[str, tuple[str, object, str]]] = {}
        connectors: dict[str, dict[str, _Connector]] = {}
        for elems in parts["ssd:Elements"]:
            found = self.children(elems, where, ("ssd:Component",))
            for elem in found["ssd:Component"]:
                comp, params, conns = self.component(elem)
                if comp.name in connectors:
                    raise AssemblyError(f"{self.archive}: {where}: two elements are called "
                                        f"{comp.name!r}")
                components.append(comp)
                connectors[comp.name] = conns
                all_params[comp.name] = {n: (t, v, u) for n, t, v, u in params}
        if not components:
            raise AssemblyError(f"{self.archive}: {where} has no components")
        # system-level bindings name parameters hierarchically: component.parameter
        for name, type_, value, unit in self.bindings(
                next(iter(parts["ssd:ParameterBindings"]), None), where):
            comp, sep, pname = name.partition(".")
            if not sep or comp not in all_params or "." in pname:
                raise self.refuse(f"{where} ssd:ParameterBindings",
                                  f"parameter {name!r} (system-level names are "
                                  "'component.parameter' of a component of this system)")
            all_params[comp][pname] = (type_, value, unit)

        links: list[tuple[str, str, str, str]] = []
        for conns in parts["ssd:Connections"]:
            for i, conn in enumerate(self.children(conns, where, ("ssd:Connection",))
                                     ["ssd:Connection"], start=1):
                links.append(self.connection(conn, i, connectors))

        infos = self.check_components(components, connectors, all_params)
        components = [
            dataclasses.replace(c, parameters={
                n: _coerce(v, t, infos[c.name].variables.get(n))
                for n, (t, v, _) in all_params[c.name].items()})
            for c in components
        ]
        experiment, record = self.experiment(
            next(iter(top["ssd:DefaultExperiment"]), None),
            next(iter(parts["ssd:Annotations"]), None), [c.name for c in components])
        # FMUs are looked up in their common folder (resources/), so that a role swap
        # by file name (--position pid) finds the other FMUs the archive carries
        paths = [(self.base / c.fmu).resolve() for c in components]
        folder = Path(os.path.commonpath([p.parent for p in paths]))
        components = [dataclasses.replace(c, fmu=p.relative_to(folder).as_posix())
                      for c, p in zip(components, paths, strict=True)]
        return Assembly(
            name=sys_name,
            experiment=experiment,
            components=tuple(components),
            connections=_bundle(links),
            record=record,
            description=system.get("description", "") or root.get("description", ""),
            fmu_dir=folder,
            source=self.archive.resolve(),
        )

    def connection(self, conn: ET.Element, index: int,
                   connectors: Mapping[str, Mapping[str, _Connector]]):
        where = f"ssd:Connection #{index}"
        ends = [conn.get(k) for k in ("startElement", "startConnector", "endElement",
                                      "endConnector")]
        if not ends[0] or not ends[2]:
            raise self.refuse(where, f"connection {ends[1]!r} -> {ends[3]!r} to or from the "
                              "system itself (element-to-element connections only)")
        where = f"ssd:Connection #{index} {ends[0]}.{ends[1]} -> {ends[2]}.{ends[3]}"
        self.children(conn, where, (), ("ssd:ConnectionGeometry", "ssd:Annotations"))
        found = []
        for element, name in ((ends[0], ends[1]), (ends[2], ends[3])):
            if element not in connectors:
                raise AssemblyError(f"{self.archive}: {where}: no element {element!r}")
            connector = connectors[element].get(name or "")
            if connector is None:
                raise AssemblyError(f"{self.archive}: {where}: element {element!r} declares no "
                                    f"connector {name!r}")
            found.append(connector)
        start, end = found
        if (start.kind, end.kind) == ("input", "output"):  # written end to start
            ends = [ends[2], ends[3], ends[0], ends[1]]
            start, end = end, start
        if (start.kind, end.kind) != ("output", "input"):
            raise self.refuse(where, f"a connection from a {start.kind} to a {end.kind} "
                              "(output to input only)")
        if (start.unit and end.unit and start.unit != end.unit
                and conn.get("suppressUnitConversion", "false") not in ("true", "1")):
            raise self.refuse(where, f"unit conversion {start.unit!r} -> {end.unit!r}")
        return ends[0], ends[1], ends[2], ends[3]

    def check_components(self, components, connectors, params) -> dict[str, FMUInfo]:
        """Connectors and parameter units against the model descriptions."""
        infos = {}
        for comp in components:
            where = f"ssd:Component {comp.name!r}"
            try:
                info = fmu_info(self.base / comp.fmu)
            except FMUFormatError as exc:
                raise AssemblyError(f"{self.archive}: {where}: {exc}") from None
            infos[comp.name] = info
            for conn in connectors[comp.name].values():
                var = info.variables.get(conn.name)
                if var is None or var.causality != conn.kind:
                    raise AssemblyError(
                        f"{self.archive}: {where}: connector {conn.name!r} ({conn.kind}) is not "
                        f"a{'n' if conn.kind[0] in 'io' else ''} {conn.kind} of {info.path.name}"
                    )
                if conn.type is not None and ssp_type(conn.type) != ssp_type(var.type):
                    raise AssemblyError(
                        f"{self.archive}: {where}: connector {conn.name!r} is ssc:{conn.type}, "
                        f"but {info.path.name} declares {conn.name!r} {var.type} (SSP types "
                        "must match the FMU's; Enumeration and Integer count as alike)"
                    )
            for pname, (_, _, unit) in params[comp.name].items():
                var = info.variables.get(pname)
                if var is not None and unit and var.unit and unit != var.unit:
                    raise self.refuse(f"{where} parameter {pname!r}",
                                      f"unit conversion {unit!r} -> {var.unit!r}")
        return infos

    def time_value(self, text: str, what: str, positive: bool = False) -> float:
        """A time attribute, read as the TOML reader reads ``[experiment]``: a finite
        number, positive for a step."""
        try:
            value = float(text)
        except (TypeError, ValueError):
            raise AssemblyError(f"{self.archive}: {what} = {text!r}: must be a number") from None
        if not math.isfinite(value):
            raise AssemblyError(f"{self.archive}: {what} = {text!r}: must be finite")
        if positive and value <= 0.0:
            raise AssemblyError(f"{self.archive}: {what} = {text!r}: a step must be positive")
        return value

    def experiment(self, default: ET.Element | None, annotations: ET.Element | None,
                   names: list[str]) -> tuple[Experiment, tuple[str, ...] | None]:
        t_start, t_end = 0.0, None
        step = None
        if default is not None:
            self.children(default, "ssd:DefaultExperiment", ("ssd:Annotations",))
            t_start = self.time_value(default.get("startTime", "0"),
                                      "ssd:DefaultExperiment startTime")
            if default.get("stopTime") is not None:
                t_end = self.time_value(default.get("stopTime"),
                                        "ssd:DefaultExperiment stopTime")
            step = self.osp_step(default.find("ssd:Annotations", NS))
            if step is not None:
                step = self.time_value(repr(step), "the FixedStepAlgorithm step", True)
        ours = self.annotations(annotations, "Assembly")
        ordering, order, record = None, (), None
        if ours is not None:
            if ours.get("step"):
                step = self.time_value(ours.get("step"),
                                       f"annotation {ANNOTATION_TYPE} step", True)
            ordering = ours.get("ordering") or None
            order = tuple(ours.get("order", "").split())
            patterns = [r.get("signals", "") for r in ours.findall("qf:Record", NS)]
            if patterns:
                record = tuple(patterns)
            elif ours.get("record") == "none":
                record = ()
        step = DEFAULT_STEP if step is None else step
        if t_end is None:
            t_end = t_start + DEFAULT_DURATION
        if ordering is None:
            ordering = "gauss-seidel" if order else "jacobi"
        if ordering not in ("gauss-seidel", "jacobi"):
            raise AssemblyError(f"{self.archive}: annotation {ANNOTATION_TYPE}: ordering "
                                f"{ordering!r} is not gauss-seidel or jacobi")
        return Experiment(step=step, t_end=t_end, t_start=t_start, ordering=ordering,
                          order=order), record


def _parse_value(text: str, type_: str) -> object:
    text = text.strip()
    if type_ == "Real":
        return float(text)
    if type_ == "Integer":
        return int(text)
    if type_ == "Boolean":
        if text in ("true", "1"):
            return True
        if text in ("false", "0"):
            return False
        raise ValueError(text)
    return text


def _coerce(value: object, ssv_type: str, variable) -> object:
    """An SSV value for an FMU variable (None: unknown, check_assembly names it): an
    Integer value may feed a Real parameter."""
    if variable is not None and variable.type == "Real" and ssv_type == "Integer":
        return float(value)
    return value


def _bundle(links: list[tuple[str, str, str, str]]) -> tuple[Connection, ...]:
    """Consecutive links between the same two components become one Connection."""
    out: list[Connection] = []
    for src, out_name, dst, in_name in links:
        if out and out[-1].source == src and out[-1].target == dst:
            last = out.pop()
            out.append(Connection(src, dst, (*last.signals, (out_name, in_name))))
        else:
            out.append(Connection(src, dst, ((out_name, in_name),)))
    return tuple(out)


def read_ssp(path: str | os.PathLike, cache_dir: str | os.PathLike | None = None) -> Assembly:
    """Read an SSP archive (or an unpacked one: a folder, or its ``.ssd`` file).

    Parameters
    ----------
    path : str or PathLike
        ``.ssp`` file, folder holding ``SystemStructure.ssd``, or an ``.ssd`` file.
    cache_dir : str or PathLike, optional
        Where archives are extracted (default
        :func:`~orchestrator.cosim.system.ssp_cache.cache_root`); an archive is extracted
        once, into a folder named after its content hash.

    Returns
    -------
    Assembly
        Components refer to the FMUs in the extraction folder (``fmu_dir``); parameters
        are the bindings, converted to the FMUs' types. Not yet checked against the FMUs
        beyond the connectors (:func:`orchestrator.cosim.system.checks.check_assembly` does that).

    Raises
    ------
    AssemblyError
        For a missing or malformed file, and for anything outside the supported subset
        (naming the element).
    """
    path = Path(path)
    if not path.exists():
        raise AssemblyError(f"SSP file not found: {path}")
    if path.is_dir():
        ssd = path / SSD_NAME
    elif path.suffix.lower() == ".ssd":
        ssd = path
    else:
        entry, _ = extract(path, Path(cache_dir) if cache_dir is not None else None)
        try:
            if not (entry / SSD_NAME).is_file():
                raise AssemblyError(f"{path}: no {SSD_NAME} at the top of the archive")
            return _Reader(entry / SSD_NAME, path).read()
        except AssemblyError:  # a refused archive leaves nothing in the cache
            forget(entry)
            raise
    if not ssd.is_file():
        raise AssemblyError(f"{path}: no {SSD_NAME} at the top of the archive")
    return _Reader(ssd, path).read()


def load_ssp(path: str | os.PathLike, fmu_dir: str | os.PathLike | None = None,
             check: bool = True) -> Assembly:
    """:func:`read_ssp`, then what :func:`~orchestrator.cosim.system.load.load_assembly` does after
    reading a file: an optional ``fmu_dir`` override and the check against the FMUs."""
    assembly = read_ssp(path)
    if fmu_dir is not None:
        folder = Path(fmu_dir).resolve()
        comps = tuple(dataclasses.replace(c, fmu=Path(c.fmu).name) for c in assembly.components)
        assembly = dataclasses.replace(assembly, components=comps, fmu_dir=folder)
    if check:
        check_assembly(assembly)
    return assembly
