'''Reading an assembly TOML file: which FMUs, their parameters, their connections and
the experiment.

:func:`read_toml` reads a file (:func:`orchestrator.cosim.system.load.load_assembly` also
reads SSP, by suffix), :func:`parse_assembly` a parsed table;
:func:`orchestrator.cosim.system.toml_writer.write_assembly` writes one.
:func:`orchestrator.cosim.system.checks.check_assembly` checks it against the FMUs' model
descriptions before anything is instantiated, and resolves it into the
``CheckedAssembly`` that the master runs. The data structures are generic: the master
knows nothing about quadrotors.

Format
------
::

    name = "paper"
    description = "..."
    fmu_dir = "../fmus"          # where fmu files are looked up, relative to this file

    [experiment]
    step = 0.001                 # base communication step h, s
    t_end = 100.0                # must be t_start + N*h for an integer N
    t_start = 0.0                # default 0
    ordering = "gauss-seidel"    # or "jacobi"; default: gauss-seidel if `order` is given
    order = ["position", "attitude", "plant", "trajectory"]
                                 # Gauss-Seidel stepping order: every component once
                                 # (required for gauss-seidel, optional for jacobi)

    [components.trajectory]      # component names: letters, digits, "_" (no dots)
    fmu = "Trajectory.fmu"       # relative to fmu_dir, or an absolute path
    role = "trajectory"          # free-form role tag (CLI flags swap the FMU of a role)
    every = 1                    # multi-rate: steps every `every` base steps, with step
                                 # every*h (default 1); N must be a multiple of it

    [components.trajectory.parameters]   # start values: parameters, initial="exact" or
                                         # "approx" variables, inputs (FMI 2.0)
    shape = 0                    # any type, by FMI name
    "F1[1,1]" = 0.0              # FMI array names need quotes ...
    xbar_scale = [1.0, 2.0]      # ... or a list: xbar_scale[1], xbar_scale[2]
    G = [[57.3, 0.0], [0.0, 57.3]]   # nested list: G[1,1], G[1,2], G[2,1], G[2,2]

    [components.plant]
    fmu = "QuadrotorPlant.fmu"
    role = "plant"

    [[connections]]
    from = "trajectory"
    to = "position"
    signals = ["xd", "yd", "zd", "vxd"]   # same name both sides, or "src->dst",
                                          # e.g. "phi_m->phi"

    [record]
    signals = ["plant.*", "position.T"]   # optional; default every output of every
                                          # component; a part with * or ? is a glob
                                          # (fnmatch; a literal [ is [[]), else literal

The structure is checked here (unknown keys are refused: a misspelt ``evry`` would
otherwise be ignored); the rules against the FMUs are listed in :mod:`.checks`.
'''

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path

from orchestrator.cosim.system.checks import check_assembly
from orchestrator.cosim.system.errors import AssemblyError, check_keys
from orchestrator.cosim.system.model import (
    COMPONENT_NAME,
    Assembly,
    Component,
    Connection,
    ParamValue,
    expand_parameter,
    parse_experiment,
    parse_record,
)

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

__all__ = ["parse_assembly", "read_toml"]

_TOP_KEYS = ("name", "description", "fmu_dir", "experiment", "components", "connections",
             "record")
_COMPONENT_KEYS = ("fmu", "role", "every", "feedthrough", "parameters", "description")
_CONNECTION_KEYS = ("from", "to", "signals")


def _parse_component(name: str, table: Mapping) -> Component:
    where = f"[components.{name}]"
    if not isinstance(table, Mapping):
        raise AssemblyError(f"{where}: expected a table")
    if not COMPONENT_NAME.fullmatch(name):
        raise AssemblyError(f"{where}: a component name is letters, digits and '_'")
    check_keys(table, _COMPONENT_KEYS, where)
    fmu = table.get("fmu")
    if not isinstance(fmu, str) or not fmu:
        raise AssemblyError(f"{where}: missing 'fmu' (the FMU file name)")
    every = table.get("every", 1)
    if isinstance(every, bool) or not isinstance(every, int) or every < 1:
        raise AssemblyError(f"{where}: 'every' must be an integer >= 1, got {every!r}")
    params_table = table.get("parameters", {})
    if not isinstance(params_table, Mapping):
        raise AssemblyError(f"{where}: 'parameters' must be a table")
    params: dict[str, ParamValue] = {}
    arrays: dict[str, tuple[str, ...]] = {}
    for key, value in params_table.items():
        expanded = expand_parameter(key, value, f"{where}.parameters")
        params.update(expanded)
        if isinstance(value, list | tuple):
            arrays[key] = tuple(expanded)
    role = table.get("role", "")
    description = table.get("description", "")
    if not isinstance(role, str) or not isinstance(description, str):
        raise AssemblyError(f"{where}: 'role' and 'description' must be strings")
    feedthrough = table.get("feedthrough", True)
    if not isinstance(feedthrough, bool):
        raise AssemblyError(f"{where}: 'feedthrough' must be true or false, got "
                            f"{feedthrough!r}")
    return Component(name, fmu, role, every, params, description, feedthrough, arrays)


def _parse_signal(text: object, where: str) -> tuple[str, str]:
    if not isinstance(text, str) or not text.strip():
        raise AssemblyError(f"{where}: a signal is a name or 'src->dst', got {text!r}")
    if "->" in text:
        src, _, dst = text.partition("->")
        src, dst = src.strip(), dst.strip()
        if not src or not dst or "->" in dst:
            raise AssemblyError(f"{where}: malformed signal {text!r}")
        return src, dst
    name = text.strip()
    return name, name


def _parse_connection(index: int, table: Mapping) -> Connection:
    where = f"[[connections]] #{index + 1}"
    if not isinstance(table, Mapping):
        raise AssemblyError(f"{where}: expected a table")
    check_keys(table, _CONNECTION_KEYS, where)
    for key in _CONNECTION_KEYS:
        if key not in table:
            raise AssemblyError(f"{where}: missing {key!r}")
    src, dst, signals = table["from"], table["to"], table["signals"]
    if not isinstance(src, str) or not isinstance(dst, str):
        raise AssemblyError(f"{where}: 'from' and 'to' must be component names")
    if isinstance(signals, str) or not isinstance(signals, list):
        raise AssemblyError(f"{where}: 'signals' must be a list")
    if not signals:
        raise AssemblyError(f"{where} ({src} -> {dst}): 'signals' is empty; a connection "
                            "carries at least one signal")
    where = f"connection {src} -> {dst}"
    return Connection(src, dst, tuple(_parse_signal(s, where) for s in signals))



def parse_assembly(
    data: Mapping,
    base_dir: str | os.PathLike = ".",
    source: str | os.PathLike | None = None,
) -> Assembly:
    """Build an :class:`Assembly` from a parsed TOML table (structure checks only).

    Parameters
    ----------
    data : Mapping
        The TOML document.
    base_dir : str or PathLike
        Folder against which ``fmu_dir`` is resolved (the file's folder).
    source : str or PathLike, optional
        The file, for messages.

    Returns
    -------
    Assembly
    """
    check_keys(data, _TOP_KEYS, "assembly")
    name = data.get("name", Path(source).stem if source else "assembly")
    description = data.get("description", "")
    if not isinstance(name, str) or not isinstance(description, str):
        raise AssemblyError("assembly: 'name' and 'description' must be strings")
    fmu_dir = data.get("fmu_dir", ".")
    if not isinstance(fmu_dir, str):
        raise AssemblyError("assembly: 'fmu_dir' must be a string")
    origin = (f"fmu_dir = {json.dumps(fmu_dir)} of {Path(source).name}, relative to its "
              f"folder" if "fmu_dir" in data else "the assembly's folder (no fmu_dir)") \
        if source else "the assembly's fmu_dir"
    experiment = parse_experiment(data.get("experiment", {}))
    comps_table = data.get("components", {})
    if not isinstance(comps_table, Mapping) or not comps_table:
        raise AssemblyError("assembly: no [components.<name>] tables")
    components = tuple(_parse_component(n, t) for n, t in comps_table.items())
    conns = data.get("connections", [])
    if not isinstance(conns, list):
        raise AssemblyError("assembly: 'connections' must be an array of tables")
    connections = tuple(_parse_connection(i, t) for i, t in enumerate(conns))
    record = parse_record(data["record"]) if "record" in data else None
    return Assembly(
        name=name,
        experiment=experiment,
        components=components,
        connections=connections,
        record=record,
        description=description,
        fmu_dir=(Path(base_dir) / fmu_dir).resolve(),
        source=Path(source).resolve() if source else None,
        fmu_dir_origin=origin,
    )


def read_toml(
    path: str | os.PathLike, fmu_dir: str | os.PathLike | None = None, check: bool = True
) -> Assembly:
    """Read an assembly TOML file and (by default) check it against the FMUs.

    :func:`orchestrator.cosim.system.load.load_assembly` chooses this reader or the SSP reader
    by the file's suffix; call that one unless the file is known to be TOML.

    Parameters
    ----------
    path : str or PathLike
        The TOML file.
    fmu_dir : str or PathLike, optional
        Override the file's ``fmu_dir``.
    check : bool
        Run :func:`~orchestrator.cosim.system.checks.check_assembly` now (it reads the
        model descriptions; nothing is instantiated).

    Returns
    -------
    Assembly

    Raises
    ------
    AssemblyError
        On any error in the file or against the FMUs.
    """
    path = Path(path)
    if path.suffix.lower() == ".ssp":
        raise AssemblyError(
            f"{path}: an SSP archive, not TOML; orchestrator.cosim.system.load.load_assembly "
            "reads both"
        )
    try:
        with path.open("rb") as handle:
            data = tomllib.load(handle)
    except FileNotFoundError as exc:
        raise AssemblyError(f"assembly file not found: {path}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise AssemblyError(f"{path}: not valid TOML ({exc})") from exc
    try:
        assembly = parse_assembly(data, base_dir=path.parent, source=path)
    except AssemblyError as exc:
        raise AssemblyError(f"{path}: {exc}") from None
    if fmu_dir is not None:
        assembly = assembly.with_fmu_dir(fmu_dir)
    if check:
        check_assembly(assembly)
    return assembly
