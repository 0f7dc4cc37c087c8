"""Build every quadfmu FMU, deterministically, with a clean modelDescription.

Each FMU is built by pythonfmu from its thin script, then re-packed:

- the bundled code is the same for every FMU: the packages of
  :data:`fmu_base.bundle.PACKAGES` (``.py`` and ``.json`` files) and
  ``quadfmu_bundle.txt`` with their digest, checked when an FMU starts;
- modelDescription.xml gets a GUID derived from the digest, the FMU's name
  and the build options (no generation time), a unit on every Real
  variable with ``UnitDefinitions``, a ``DefaultExperiment``, a vendor
  annotation listing the interval outputs (docs/timing.md, Interval and instant outputs), and a
  ModelStructure
  that declares every output with ``dependencies=""`` both under
  ``Outputs`` and ``InitialUnknowns`` (no output feeds through);
- ``binaries/linux64/<model>.so`` is quadfmu's loader (:mod:`orchestrator.fmubuild.loader`),
  pythonfmu's library moves beside it as ``<model>.pythonfmu.so``, and
  ``resources/quadfmu_requires.txt`` lists the modules beyond the standard library that
  the FMU imports when it runs (numpy for some), which the loader checks in an interpreter
  it starts (docs/hosts.md);
- the slave script starts with a few lines that load ``fmu_base/boot.py`` from the FMU's
  own folder (several FMUs in turn in one process: docs/hosts.md);
- the zip has sorted entries, fixed times and permissions.

A rebuild of unchanged sources is therefore byte-identical, and the
staleness test is a byte comparison.
"""

from __future__ import annotations

import ast
import importlib
import io
import json
import os
import shutil
import subprocess
import sys
import tempfile
import uuid
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from fmu_base import bundle
from fmu_base.ports import expand
from orchestrator.cosim.files import atomic_write
from orchestrator.fmubuild import loader
from orchestrator.fmubuild.catalogue import FMUS, FmuSpec

BUILD_OPTIONS = {"canGetAndSetFMUstate": True, "canSerializeFMUstate": True}
DEFAULT_EXPERIMENT = {"startTime": "0", "stopTime": "10", "stepSize": "0.001"}
ZIP_TIME = (1980, 1, 1, 0, 0, 0)
#: the resources file listing the modules an FMU needs beyond the standard library
REQUIRES_FILE = "quadfmu_requires.txt"
#: where the loader and pythonfmu's library go in the FMU
LINUX = "binaries/linux64/"

#: the lines put at the head of every FMU's script (after its docstring and __future__)
BOOT_PREFIX = """\
def _quadfmu_adopt():  # docs/hosts.md, Threads and several FMUs in one process
    import importlib.util
    import os
    import sys
    # this folder, or (when pythonfmu runs this text again in a module imported from an
    # FMU folder since removed) the folder pythonfmu has just put first on sys.path
    for here in (os.path.dirname(os.path.abspath(__file__)), sys.path[0] if sys.path else ""):
        path = os.path.join(here, "fmu_base", "boot.py")
        if os.path.isfile(path):
            break
    else:
        return
    spec = importlib.util.spec_from_file_location("_quadfmu_boot", path)
    boot = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(boot)
    boot.adopt(__name__, getattr(__spec__, "_initializing", True))


_quadfmu_adopt()
del _quadfmu_adopt
"""

#: run in a fresh interpreter on an FMU's resources: which non-standard modules it imports
#: when it is instantiated, initialised and stepped once
_REQUIRES_PROBE = """\
import json, os, sys
before = set(sys.modules)
module = __import__(sys.argv[1])
cls = getattr(module, sys.argv[2])
slave = cls(instance_name="probe", resources=sys.argv[3])
slave.setup_experiment(0.0)
slave.enter_initialization_mode()
slave.exit_initialization_mode()
slave.do_step(0.0, 1e-3)
here = os.path.abspath(sys.argv[3]) + os.sep
new = {m.split(".")[0] for m in set(sys.modules) - before}
mods = []
for m in sorted(new - set(sys.stdlib_module_names) - {"pythonfmu", "_distutils_hack"}):
    f = getattr(sys.modules.get(m), "__file__", None)  # None: built in (cython_runtime)
    if f and not os.path.abspath(f).startswith(here) and not m.startswith("_"):
        mods.append(m)
print(json.dumps(mods))
"""


def available() -> tuple[FmuSpec, ...]:
    """The FMUs whose script exists in this source tree."""
    out = []
    for spec in FMUS:
        if importlib.util.find_spec(spec.module) is not None:
            out.append(spec)
    return tuple(out)


def source_dirs() -> list[Path]:
    return bundle.loaded_package_dirs()


def stage_bundle(dest: Path) -> tuple[list[Path], str]:
    """Copy the bundled packages into ``dest``; return their dirs and digest."""
    dirs = []
    for src in source_dirs():
        target = dest / src.name
        for rel, path in bundle.package_files(src):
            out = dest / rel
            out.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(path, out)
        dirs.append(target)
    digest = bundle.digest_dirs(dirs)
    return dirs, digest


def _slave_class(spec: FmuSpec):
    module = importlib.import_module(spec.module)
    return getattr(module, spec.name)


def rewrite_model_description(xml_bytes: bytes, cls, spec: FmuSpec, digest: str) -> bytes:
    """Post-process pythonfmu's modelDescription.xml (see the module docstring)."""
    root = ET.fromstring(xml_bytes)
    root.set("guid", "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, _guid_seed(spec, digest))) + "}")
    root.attrib.pop("generationDateAndTime", None)
    root.set("generationTool", f"quadfmu build (pythonfmu {_pythonfmu_version()})")
    if cls.DESCRIPTION:
        root.set("description", cls.DESCRIPTION)

    declared = {}
    for group in (cls.INPUTS, cls.OUTPUTS, cls.PARAMETERS):
        for name, var, _ in expand(group):
            declared[name] = var
    units = sorted({v.unit for v in declared.values() if v.type == "Real"})

    # children in the FMI 2.0 order
    cosim = root.find("CoSimulation")
    for tag in ("UnitDefinitions", "DefaultExperiment", "VendorAnnotations"):
        for el in root.findall(tag):
            root.remove(el)
    idx = list(root).index(cosim) + 1
    unit_defs = ET.Element("UnitDefinitions")
    for u in units:
        ET.SubElement(unit_defs, "Unit", {"name": u})
    root.insert(idx, unit_defs)
    mv = root.find("ModelVariables")
    mv_idx = list(root).index(mv)
    root.insert(mv_idx, ET.Element("DefaultExperiment", DEFAULT_EXPERIMENT))
    vendor = ET.Element("VendorAnnotations")
    tool = ET.SubElement(vendor, "Tool", {"name": "quadfmu"})
    interval = " ".join(v.name for v in cls.OUTPUTS if v.interval)
    ET.SubElement(tool, "Timing", {"interval": interval, "bundle": digest})
    root.insert(mv_idx + 1, vendor)

    outputs = []
    for i, sv in enumerate(mv.findall("ScalarVariable"), start=1):
        name = sv.get("name")
        var = declared.get(name)
        if var is None:
            raise RuntimeError(f"{spec.name}: variable {name} is registered but not declared")
        real = sv.find("Real")
        if real is not None:
            real.set("unit", var.unit)
        if not sv.get("description"):
            sv.set("description", var.description)
        if sv.get("causality") == "output":
            outputs.append(i)

    for el in root.findall("ModelStructure"):
        root.remove(el)
    ms = ET.SubElement(root, "ModelStructure")
    if outputs:
        out_el = ET.SubElement(ms, "Outputs")
        for i in outputs:
            ET.SubElement(out_el, "Unknown", {"index": str(i), "dependencies": ""})
        init_el = ET.SubElement(ms, "InitialUnknowns")
        for i in outputs:
            ET.SubElement(init_el, "Unknown", {"index": str(i), "dependencies": ""})

    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"


def _guid_seed(spec: FmuSpec, digest: str) -> str:
    opts = ",".join(f"{k}={v}" for k, v in sorted(BUILD_OPTIONS.items()))
    binary = loader.record().get("binary_sha256", "")
    return f"quadfmu:{spec.name}:{digest}:{opts}:{_pythonfmu_version()}:loader={binary}"


def _pythonfmu_version() -> str:
    from pythonfmu import __version__

    return __version__


def boot_script(text: str) -> str:
    """A slave script with :data:`BOOT_PREFIX` after its docstring and __future__ imports."""
    body = ast.parse(text).body
    at = 0
    for i, node in enumerate(body):
        if i == 0 and isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant):
            at = node.end_lineno
        elif isinstance(node, ast.ImportFrom) and node.module == "__future__":
            at = node.end_lineno
        else:
            break
    lines = text.splitlines(keepends=True)
    return "".join(lines[:at]) + "\n" + BOOT_PREFIX + "".join(lines[at:])


def required_modules(spec: FmuSpec, resources: Path) -> list[str]:
    """The modules beyond the standard library that the FMU imports when it runs.

    Found by running its slave (instantiate, initialise, one step) in a fresh interpreter
    on its staged resources, so what is listed is what is really imported.
    """
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    proc = subprocess.run(
        [sys.executable, "-c", _REQUIRES_PROBE, spec.script_name, spec.name, str(resources)],
        capture_output=True, text=True, cwd=resources, env=env, timeout=300)
    if proc.returncode != 0:
        raise RuntimeError(f"{spec.name}: cannot tell which modules it needs: {proc.stderr}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def repack(raw: Path, dest: Path, md: bytes, requires: list[str] | None = None,
           model: str | None = None) -> None:
    """Write ``raw``'s entries to ``dest`` sorted, with fixed times and modes.

    With ``model``, its ``binaries/linux64/<model>.so`` becomes the loader and pythonfmu's
    library moves beside it; ``requires`` becomes ``resources/quadfmu_requires.txt``.
    """
    entries = {}
    with zipfile.ZipFile(raw) as z:
        for info in z.infolist():
            if info.is_dir() or "__pycache__" in info.filename:
                continue
            entries[info.filename] = z.read(info)
    entries["modelDescription.xml"] = md
    if model is not None:
        so = f"{LINUX}{model}.so"
        entries[f"{LINUX}{model}{loader.WRAPPER_SUFFIX}"] = entries.pop(so)
        entries[so] = loader.committed_binary()
    if requires is not None:
        entries[f"resources/{REQUIRES_FILE}"] = "".join(f"{m}\n" for m in requires).encode()
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for name in sorted(entries):
            zi = zipfile.ZipInfo(name, date_time=ZIP_TIME)
            zi.compress_type = zipfile.ZIP_DEFLATED
            zi.external_attr = 0o644 << 16
            zi.create_system = 3
            z.writestr(zi, entries[name], compresslevel=9)
    atomic_write(dest, buf.getvalue())  # an interrupted build leaves no partial file


def _check_pythonfmu_binaries() -> None:
    """pythonfmu's builder copies its binaries from beside its own package; refuse a
    pythonfmu imported from a flown FMU's resources (which has none: docs/tools.md,
    Several FMUs in turn) instead of building FMUs without binaries."""
    import pythonfmu

    home = Path(pythonfmu.__file__).parent
    if not (home / "resources" / "binaries" / "linux64").is_dir():
        raise RuntimeError(
            f"pythonfmu in this process was imported from {home}, which has no binaries (an "
            "FMU flown earlier in this process brought that copy): build in a fresh process, "
            "or import pythonfmu before the first FMU is loaded")


def build_fmu(spec: FmuSpec, out_dir: Path) -> Path:
    """Build one FMU into ``out_dir``; return its path."""
    from pythonfmu.builder import FmuBuilder

    _check_pythonfmu_binaries()

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cls = _slave_class(spec)
    with tempfile.TemporaryDirectory(prefix="quadfmu_build_") as tmp:
        tmp = Path(tmp)
        stage = tmp / "stage"
        stage.mkdir()
        dirs, digest = stage_bundle(stage)
        (stage / bundle.DIGEST_FILE).write_text(digest + "\n")
        script = stage / f"{spec.script_name}.py"
        source = Path(importlib.import_module(spec.module).__file__).read_text()
        script.write_text(boot_script(source))
        raw_dir = tmp / "raw"
        old_path = list(sys.path)
        try:
            raw = FmuBuilder.build_FMU(
                script,
                dest=raw_dir,
                project_files=[*dirs, stage / bundle.DIGEST_FILE],
                **BUILD_OPTIONS,
            )
        finally:
            sys.path[:] = old_path
        with zipfile.ZipFile(raw) as z:
            md = rewrite_model_description(z.read("modelDescription.xml"), cls, spec, digest)
        dest = out_dir / f"{spec.name}.fmu"
        repack(Path(raw), dest, md, required_modules(spec, stage), spec.name)
    return dest


def build_all(out_dir: Path, names=None, progress=None) -> list[Path]:
    """Build the FMUs (all available, or those named) into ``out_dir``."""
    specs = available()
    if names:
        known = {s.name: s for s in FMUS}
        unknown = [n for n in names if n not in known]
        if unknown:
            raise ValueError(f"unknown FMU {unknown}; known: {sorted(known)}")
        specs = tuple(known[n] for n in names)
    paths = []
    for spec in specs:
        p = build_fmu(spec, out_dir)
        if progress:
            progress(p)
        paths.append(p)
    return paths


def validate(path: Path) -> list[str]:
    """fmpy's validator messages for one FMU (empty when clean)."""
    from fmpy.validation import validate_fmu

    return list(validate_fmu(str(path)))
