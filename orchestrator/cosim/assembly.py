'''Assemblies: which FMUs, their parameters, their connections and the experiment.

An assembly is a TOML file, read by :func:`read_toml` (or
:func:`orchestrator.cosim.load.load_assembly`, which also reads SSP) and written by
:func:`write_assembly`. :func:`check_assembly` checks it against the FMUs' model
descriptions before anything is instantiated, and resolves it into the
:class:`CheckedAssembly` that the master runs. The data structures are generic: the
master knows nothing about quadrotors.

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

Rules checked (each failure names the component and the variable, and suggests the
closest name): every FMU file exists and is FMI 2.0 co-simulation; parameters exist, are
settable before initialisation (FMI 2.0: parameters, ``initial="exact"``/``"approx"``,
inputs) and fit their type; a connection runs from an output to an input of a like type
(Enumeration and Integer alike); no input is connected twice; no cycle of direct
feedthrough (``feedthrough = false`` on a component overrides its FMU's dependencies);
``t_end`` and ``step`` default to the FMUs' DefaultExperiment (refused if they
disagree); the Gauss-Seidel order names every component exactly once; ``t_end -
t_start`` is an integer multiple N of ``step`` (to
1e-9 relative) and N a multiple of every component's ``every``; every record pattern
matches at least one output. Unconnected inputs keep their start values. Unknown keys
are refused (a misspelt ``evry`` would otherwise be ignored).
'''

from __future__ import annotations

import dataclasses
import difflib
import fnmatch
import json
import math
import os
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

from orchestrator.cosim.files import atomic_write
from orchestrator.cosim.fmu import FMUFormatError, FMUInfo, coerce_value, fmu_info
from orchestrator.cosim.graph import PortOp, find_loop, format_loop, propagation

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

__all__ = [
    "ORDERINGS",
    "Assembly",
    "AssemblyError",
    "CheckedAssembly",
    "Component",
    "Connection",
    "Experiment",
    "Link",
    "START_RULE",
    "check_assembly",
    "dumps_assembly",
    "is_glob",
    "load_assembly",
    "parse_assembly",
    "read_toml",
    "time_grid",
    "write_assembly",
]

#: The two stepping schemes.
ORDERINGS = ("gauss-seidel", "jacobi")

ParamValue = float | int | bool | str

_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")
_TOP_KEYS = ("name", "description", "fmu_dir", "experiment", "components", "connections",
             "record")
_EXPERIMENT_KEYS = ("step", "t_end", "t_start", "ordering", "order")
_COMPONENT_KEYS = ("fmu", "role", "every", "feedthrough", "parameters", "description")
_CONNECTION_KEYS = ("from", "to", "signals")
_RECORD_KEYS = ("signals",)
_GRID_TOLERANCE = 1e-9


class AssemblyError(ValueError):
    """An assembly that cannot run: misspelt names, wrong connections, bad timing."""


def _suggest(name: str, candidates: Iterable[str]) -> str:
    matches = difflib.get_close_matches(name, list(candidates), n=1, cutoff=0.6)
    return f"; did you mean {matches[0]!r}?" if matches else ""


def _check_keys(table: Mapping, allowed: Sequence[str], where: str) -> None:
    for key in table:
        if key not in allowed:
            raise AssemblyError(f"{where}: unknown key {key!r}{_suggest(key, allowed)}")


# ---------------------------------------------------------------------------------------
# Data
# ---------------------------------------------------------------------------------------


def _frozen_map(mapping: Mapping | None = None) -> Mapping:
    return MappingProxyType(dict(mapping or {}))


@dataclass(frozen=True)
class Component:
    """One FMU instance of an assembly.

    Attributes
    ----------
    name : str
        Component name, unique in the assembly (no dots).
    fmu : str
        FMU file, relative to the assembly's ``fmu_dir`` or absolute.
    role : str
        Free-form role tag (e.g. ``"plant"``); empty when not given.
    every : int
        The component steps every ``every`` base steps, with step ``every * h``.
    parameters : Mapping[str, ParamValue]
        Start values by FMI name (read-only): parameters, variables with
        ``initial="exact"`` or ``"approx"``, and inputs.
    description : str
    feedthrough : bool
        False: no output depends directly on an input, whatever the FMU's
        ``ModelStructure`` says (for FMUs that omit their dependencies but have none,
        such as pythonfmu's); True (default): as the FMU declares.
    arrays : Mapping[str, tuple[str, ...]]
        For each start value given as a list: its name and the element names it gave
        (checked against the FMU's array: every element, in its shape).
    origins : Mapping[str, str]
        Where a start value came from (``"--set"``), for the messages. Neither ``arrays``
        nor ``origins`` takes part in equality (written files hold element names).
    """

    name: str
    fmu: str
    role: str = ""
    every: int = 1
    parameters: Mapping[str, ParamValue] = field(default_factory=_frozen_map)
    description: str = ""
    feedthrough: bool = True
    arrays: Mapping[str, tuple[str, ...]] = field(default_factory=_frozen_map, compare=False)
    origins: Mapping[str, str] = field(default_factory=_frozen_map, compare=False)

    def __post_init__(self):
        for key in ("parameters", "arrays", "origins"):
            if not isinstance(getattr(self, key), MappingProxyType):
                object.__setattr__(self, key, _frozen_map(getattr(self, key)))


@dataclass(frozen=True)
class Link:
    """One signal: ``source.output -> target.input``."""

    source: str
    output: str
    target: str
    input: str

    def __str__(self) -> str:
        return f"{self.source}.{self.output} -> {self.target}.{self.input}"


@dataclass(frozen=True)
class Connection:
    """A bundle of signals from one component to another, as written in the file.

    Attributes
    ----------
    source, target : str
        Component names (``from`` and ``to`` in the file).
    signals : tuple of (str, str)
        (output of source, input of target) pairs.
    """

    source: str
    target: str
    signals: tuple[tuple[str, str], ...]

    def links(self) -> tuple[Link, ...]:
        """The signals as :class:`Link` objects."""
        return tuple(Link(self.source, o, self.target, i) for o, i in self.signals)


@dataclass(frozen=True)
class Experiment:
    """Timing of a run.

    Attributes
    ----------
    step : float or None
        Base communication step h, s; None: the FMUs' ``DefaultExperiment`` stepSize.
    t_end : float or None
        End time, s; None: the FMUs' ``DefaultExperiment`` stopTime.
    t_start : float
        Start time, s; ``t_end - t_start`` must be N*h.
    ordering : str
        ``"gauss-seidel"`` or ``"jacobi"``.
    order : tuple of str
        Gauss-Seidel stepping order (every component once); may be empty for Jacobi.
    """

    step: float | None
    t_end: float | None
    t_start: float = 0.0
    ordering: str = "jacobi"
    order: tuple[str, ...] = ()


@dataclass(frozen=True)
class Assembly:
    """An assembly: components, connections, experiment and record selection.

    Build one with :func:`load_assembly` or :func:`parse_assembly`; derive variants
    with the ``with_*`` methods (each returns a new Assembly).

    Attributes
    ----------
    name : str
    experiment : Experiment
    components : tuple of Component
        In file order (the default record order).
    connections : tuple of Connection
    record : tuple of str or None
        Record patterns; None records every output of every component.
    description : str
    fmu_dir : Path
        Folder against which relative ``Component.fmu`` paths are resolved.
    source : Path or None
        The file the assembly was read from (not compared).
    fmu_dir_origin : str
        Where ``fmu_dir`` came from, for messages (not compared).
    fmu_dir_given : bool
        Whether ``fmu_dir`` was given (``--fmu-dir``, :meth:`with_fmu_dir`) rather than
        read from the file: a given folder must exist (not compared).

    An FMU named by a bare file name that is not in ``fmu_dir`` is taken from quadfmu's
    packaged FMUs when one has that name (:func:`locate_fmu`; docs/cosim.md, FMU look-up).
    """

    name: str
    experiment: Experiment
    components: tuple[Component, ...]
    connections: tuple[Connection, ...] = ()
    record: tuple[str, ...] | None = None
    description: str = ""
    fmu_dir: Path = Path(".")
    source: Path | None = field(default=None, compare=False)
    fmu_dir_origin: str = field(default="", compare=False)
    fmu_dir_given: bool = field(default=False, compare=False)

    # -- look-ups --------------------------------------------------------------------

    @property
    def component_names(self) -> tuple[str, ...]:
        """Component names in file order."""
        return tuple(c.name for c in self.components)

    def component(self, name: str) -> Component:
        """Return the component called ``name``.

        Raises
        ------
        AssemblyError
            If there is none (with the closest name).
        """
        for comp in self.components:
            if comp.name == name:
                return comp
        raise AssemblyError(
            f"assembly {self.name!r} has no component {name!r}"
            f"{_suggest(name, self.component_names)}"
        )

    def by_role(self, role: str) -> tuple[Component, ...]:
        """Components whose role is ``role``."""
        return tuple(c for c in self.components if c.role == role)

    def fmu_path(self, name: str) -> Path:
        """Absolute path of the FMU file of component ``name``: the first place of
        :func:`fmu_places` that holds it (the first place when none does)."""
        places = fmu_places(self, self.component(name).fmu)
        return next((p for p, _ in places if p.is_file()), places[0][0])

    def links(self) -> tuple[Link, ...]:
        """All signals of all connections, in file order."""
        return tuple(link for conn in self.connections for link in conn.links())

    # -- variants --------------------------------------------------------------------

    def _replace_component(self, new: Component) -> Assembly:
        comps = tuple(new if c.name == new.name else c for c in self.components)
        return dataclasses.replace(self, components=comps)

    def with_parameters(self, values: Mapping[str, object], origin: str = "") -> Assembly:
        """Override parameters, keyed ``"component.parameter"``.

        Parameters
        ----------
        values : Mapping[str, object]
            E.g. ``{"plant.m": 1.2, "attitude.G": [[...], ...]}``; lists expand to FMI
            array names as in the file format. Names are checked against the model
            description by :func:`check_assembly`.
        origin : str
            Where the values come from (``"--set"``), named in refusals.

        Returns
        -------
        Assembly
        """
        per_comp: dict[str, dict[str, ParamValue]] = {}
        arrays: dict[str, dict[str, tuple[str, ...]]] = {}
        label = f"{origin} " if origin else "override "
        for key, value in values.items():
            comp_name, sep, param = str(key).partition(".")
            if not sep or not param:
                raise AssemblyError(
                    f"{label}{key!r}: expected 'component.parameter'"
                )
            self.component(comp_name)
            expanded = _expand_parameter(param, value, f"{label}{key!r}")
            per_comp.setdefault(comp_name, {}).update(expanded)
            if isinstance(value, list | tuple):
                arrays.setdefault(comp_name, {})[param] = tuple(expanded)
        result = self
        for comp_name, params in per_comp.items():
            comp = result.component(comp_name)
            merged = {**comp.parameters, **params}
            kept_arrays = {k: v for k, v in comp.arrays.items()
                           if not any(n in params for n in v)}
            origins = {**comp.origins,
                       **{n: f"{origin} {comp_name}.{n}" for n in params if origin}}
            origins = {k: v for k, v in origins.items() if k in merged}
            result = result._replace_component(dataclasses.replace(
                comp, parameters=merged, arrays={**kept_arrays, **arrays.get(comp_name, {})},
                origins=origins))
        return result

    def with_experiment(self, **changes: object) -> Assembly:
        """Change experiment fields (``step``, ``t_end``, ``t_start``, ``ordering``,
        ``order``); values of None are ignored.

        Returns
        -------
        Assembly
        """
        _check_keys(changes, _EXPERIMENT_KEYS, "with_experiment")
        clean = {k: v for k, v in changes.items() if v is not None}
        merged = {**dataclasses.asdict(self.experiment), **clean}
        return dataclasses.replace(self, experiment=_parse_experiment(merged))

    def with_record(self, signals: Sequence[str] | None) -> Assembly:
        """Replace the record patterns (None: every output of every component)."""
        record = None if signals is None else _parse_record({"signals": list(signals)})
        return dataclasses.replace(self, record=record)

    def with_fmu_dir(self, fmu_dir: str | os.PathLike,
                     origin: str = "the FMU folder given (--fmu-dir)") -> Assembly:
        """Look FMU files up in another folder (``origin``: how messages name it)."""
        return dataclasses.replace(self, fmu_dir=Path(fmu_dir).resolve(),
                                   fmu_dir_origin=origin, fmu_dir_given=True)

    def with_fmu(self, name: str, fmu: str | os.PathLike) -> tuple[Assembly, tuple[str, ...]]:
        """Replace the FMU of one component, keeping the parameters the new FMU declares.

        Parameters
        ----------
        name : str
            Component name.
        fmu : str or PathLike
            New FMU file (relative to ``fmu_dir`` or absolute); it is read now.

        Returns
        -------
        assembly : Assembly
        dropped : tuple of str
            Parameters of the component that the new FMU does not declare (removed).
        """
        comp = self.component(name)
        fmu = str(fmu)
        info = _info_or_error(locate_fmu(self, fmu, name), name)
        declared = set(info.parameters)
        kept = {k: v for k, v in comp.parameters.items() if k in declared}
        dropped = tuple(k for k in comp.parameters if k not in declared)
        new = dataclasses.replace(comp, fmu=fmu, parameters=kept)
        return self._replace_component(new), dropped

    def with_role_fmu(
        self, role: str, fmu: str | os.PathLike
    ) -> tuple[Assembly, dict[str, tuple[str, ...]]]:
        """Replace the FMU of every component of a role (see :meth:`with_fmu`).

        Returns
        -------
        assembly : Assembly
        dropped : dict
            Component name to the parameters dropped from it.

        Raises
        ------
        AssemblyError
            If no component has the role.
        """
        comps = self.by_role(role)
        if not comps:
            roles = sorted({c.role for c in self.components if c.role})
            raise AssemblyError(
                f"assembly {self.name!r} has no component of role {role!r}"
                f"{_suggest(role, roles)}"
            )
        result, dropped = self, {}
        for comp in comps:
            result, dropped[comp.name] = result.with_fmu(comp.name, fmu)
        return result, dropped


# ---------------------------------------------------------------------------------------
# Parsing
# ---------------------------------------------------------------------------------------


def _expand_parameter(name: str, value: object, where: str) -> dict[str, ParamValue]:
    """Expand a list value into FMI array names: ``a[1]``, ``G[1,2]`` (1-based)."""
    if not isinstance(value, list | tuple):
        if not isinstance(value, bool | int | float | str):
            raise AssemblyError(f"{where}: {name!r} has the unsupported value {value!r}")
        return {name: value}
    out: dict[str, ParamValue] = {}

    def walk(item: object, index: tuple[int, ...], depth: int) -> None:
        if isinstance(item, list | tuple):
            for i, sub in enumerate(item, start=1):
                walk(sub, (*index, i), depth + 1)
        else:
            if not isinstance(item, bool | int | float | str):
                raise AssemblyError(f"{where}: {name!r} has the unsupported value {item!r}")
            out[f"{name}[{','.join(map(str, index))}]"] = item
            depths.add(depth)

    depths: set[int] = set()
    walk(value, (), 0)
    if len(depths) > 1:
        raise AssemblyError(f"{where}: {name!r} is a ragged nested list")
    return out


def _number(value: object, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise AssemblyError(f"{what} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise AssemblyError(f"{what} must be finite, got {value!r}")
    return float(value)


def _parse_experiment(table: Mapping) -> Experiment:
    _check_keys(table, _EXPERIMENT_KEYS, "[experiment]")
    step = t_end = None
    if table.get("step") is not None:
        step = _number(table["step"], "[experiment] step")
        if step <= 0.0:
            raise AssemblyError(f"[experiment] step must be positive, got {step!r}")
    if table.get("t_end") is not None:
        t_end = _number(table["t_end"], "[experiment] t_end")
    t_start = _number(table.get("t_start", 0.0), "[experiment] t_start")
    order = table.get("order", ())
    if not isinstance(order, list | tuple) or not all(isinstance(n, str) for n in order):
        raise AssemblyError(f"[experiment] order must be a list of component names: {order!r}")
    order = tuple(order)
    ordering = table.get("ordering")
    if ordering is None:
        ordering = "gauss-seidel" if order else "jacobi"
    if ordering not in ORDERINGS:
        raise AssemblyError(
            f"[experiment] ordering {ordering!r} is not one of {ORDERINGS}"
            f"{_suggest(str(ordering), ORDERINGS)}"
        )
    return Experiment(step=step, t_end=t_end, t_start=t_start, ordering=ordering, order=order)


def _parse_component(name: str, table: Mapping) -> Component:
    where = f"[components.{name}]"
    if not isinstance(table, Mapping):
        raise AssemblyError(f"{where}: expected a table")
    if not _NAME.fullmatch(name):
        raise AssemblyError(f"{where}: a component name is letters, digits and '_'")
    _check_keys(table, _COMPONENT_KEYS, where)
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
        expanded = _expand_parameter(key, value, f"{where}.parameters")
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
    _check_keys(table, _CONNECTION_KEYS, where)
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


def _parse_record(table: Mapping) -> tuple[str, ...]:
    _check_keys(table, _RECORD_KEYS, "[record]")
    signals = table.get("signals", [])
    if isinstance(signals, str) or not all(isinstance(s, str) for s in signals):
        raise AssemblyError(f"[record] signals must be a list of strings: {signals!r}")
    for pattern in signals:
        comp, sep, var = pattern.partition(".")
        if not sep or not comp or not var:
            raise AssemblyError(
                f"[record] signal {pattern!r}: expected 'component.variable' or 'component.*'"
            )
    return tuple(signals)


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
    _check_keys(data, _TOP_KEYS, "assembly")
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
    experiment = _parse_experiment(data.get("experiment", {}))
    comps_table = data.get("components", {})
    if not isinstance(comps_table, Mapping) or not comps_table:
        raise AssemblyError("assembly: no [components.<name>] tables")
    components = tuple(_parse_component(n, t) for n, t in comps_table.items())
    conns = data.get("connections", [])
    if not isinstance(conns, list):
        raise AssemblyError("assembly: 'connections' must be an array of tables")
    connections = tuple(_parse_connection(i, t) for i, t in enumerate(conns))
    record = _parse_record(data["record"]) if "record" in data else None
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

    :func:`orchestrator.cosim.load.load_assembly` chooses this reader or the SSP reader
    by the file's suffix; call that one unless the file is known to be TOML.

    Parameters
    ----------
    path : str or PathLike
        The TOML file.
    fmu_dir : str or PathLike, optional
        Override the file's ``fmu_dir``.
    check : bool
        Run :func:`check_assembly` now (it reads the model descriptions; nothing is
        instantiated).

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
            f"{path}: an SSP archive, not TOML; orchestrator.cosim.load.load_assembly "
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


#: The TOML reader under its former name (TOML files only; prefer
#: :func:`orchestrator.cosim.load.load_assembly`, which also reads SSP archives).
load_assembly = read_toml


# ---------------------------------------------------------------------------------------
# Checking
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CheckedAssembly:
    """An assembly resolved against its FMUs: everything the master needs.

    Attributes
    ----------
    assembly : Assembly
        The assembly, with ``t_end`` and ``step`` filled in from the FMUs'
        ``DefaultExperiment`` where it gave none.
    infos : Mapping[str, FMUInfo]
        Component name to its FMU's description.
    parameters : Mapping[str, Mapping[str, ParamValue]]
        Component name to its start values (parameters, initial states, inputs),
        converted to their FMI types.
    order : tuple of str
        Stepping order (the Gauss-Seidel order; for Jacobi, ``order`` or file order).
    sources : Mapping[str, tuple of (str, str, str)]
        Component name to its connected inputs as (input, source component, output),
        in the FMU's declaration order of the inputs (every type).
    outputs : Mapping[str, tuple of str]
        Component name to the outputs the master reads (connected or recorded), in
        declaration order (every type).
    columns : tuple of (str, str)
        Recorded (component, output), in record order.
    t_start, step : float
    n_steps : int
        N: the run has communication points t_k = t_start + k*step, k = 0 ... N.
    feedthrough : Mapping[str, Mapping[str, tuple of str]]
        Component -> read output -> the connected inputs on which it depends directly
        (only outputs that have some).
    init_propagation, step_propagation : tuple of PortOp
        How values are propagated during initialisation (every connected input) and
        after each Gauss-Seidel step (through the feedthrough outputs only; empty when
        no output feeds through).
    """

    assembly: Assembly
    infos: Mapping[str, FMUInfo]
    parameters: Mapping[str, Mapping[str, ParamValue]]
    order: tuple[str, ...]
    sources: Mapping[str, tuple[tuple[str, str, str], ...]]
    outputs: Mapping[str, tuple[str, ...]]
    columns: tuple[tuple[str, str], ...]
    t_start: float
    step: float
    n_steps: int
    feedthrough: Mapping[str, Mapping[str, tuple[str, ...]]] = field(
        default_factory=_frozen_map
    )
    init_propagation: tuple[PortOp, ...] = ()
    step_propagation: tuple[PortOp, ...] = ()

    @property
    def ordering(self) -> str:
        """``"gauss-seidel"`` or ``"jacobi"``."""
        return self.assembly.experiment.ordering

    @property
    def t_end(self) -> float:
        """t_N = t_start + N*h (computed from the integer N)."""
        return self.t_start + self.n_steps * self.step

    def is_interval(self, component: str, output: str) -> bool:
        """Whether an output describes the interval [t_k, t_{k+1})."""
        return output in self.infos[component].interval_outputs

    def type_of(self, component: str, variable: str) -> str:
        """The FMI type of a variable (``Real``, ``Integer``, ``Enumeration`` ...)."""
        return self.infos[component].variables[variable].type


def time_grid(experiment: Experiment) -> tuple[float, float, int]:
    """Return (t_start, h, N) with t_end = t_start + N*h, N an integer.

    Raises
    ------
    AssemblyError
        If ``step`` or ``t_end`` is None, or ``t_end - t_start`` is not within 1e-9
        (relative) of a positive integer multiple of the step.
    """
    t0, h = experiment.t_start, experiment.step
    for key in ("step", "t_end"):
        if getattr(experiment, key) is None:
            raise AssemblyError(f"[experiment]: no {key!r}")
    for key in ("t_start", "t_end", "step"):
        value = getattr(experiment, key)
        if isinstance(value, bool) or not isinstance(value, int | float) \
                or not math.isfinite(value):
            raise AssemblyError(f"[experiment] {key} = {value!r}: must be a finite number")
    if h <= 0.0:
        raise AssemblyError(f"[experiment] step = {h!r}: the step must be positive")
    span = experiment.t_end - t0
    ratio = span / h
    if not math.isfinite(ratio) or abs(ratio) > 2**53:
        raise AssemblyError(
            f"[experiment]: t_end - t_start = {span!r} s over the step {h!r} s gives "
            f"{ratio!r} steps; the number of steps must be an integer below 2**53")
    n = round(ratio)
    if n < 1 or abs(ratio - n) > _GRID_TOLERANCE * n:
        raise AssemblyError(
            f"[experiment]: t_end - t_start = {span!r} s is not a positive integer multiple "
            f"of the step {h!r} s (ratio {ratio!r})"
        )
    return t0, h, int(n)


def fmu_places(assembly: Assembly, fmu: str | os.PathLike) -> tuple[tuple[Path, str], ...]:
    """Where the FMU file ``fmu`` of a component is looked for, in order, as (file, what
    the place is) (docs/cosim.md, FMU look-up).

    An absolute path is its own only place. A relative one is looked for in the
    assembly's ``fmu_dir`` (the file's ``fmu_dir``, relative to the file, or the folder
    given by ``--fmu-dir`` / ``fmu_dir=``, which replaces it); a bare file name then in
    quadfmu's packaged FMUs (:func:`orchestrator.resources.fmu_dir`), which hold only
    quadfmu's own FMUs.
    """
    from orchestrator import resources

    path = Path(fmu)
    if path.is_absolute():
        return ((path.resolve(), "the absolute path in the assembly"),)
    first = (Path(assembly.fmu_dir) / path).resolve()
    places = [(first, assembly.fmu_dir_origin or "the assembly's fmu_dir")]
    if len(path.parts) == 1:
        packaged = (resources.fmu_dir() / path.name).resolve()
        if packaged != first and packaged.is_file():
            places.append((packaged, "quadfmu's packaged FMUs"))
    return tuple(places)


def locate_fmu(assembly: Assembly, fmu: str | os.PathLike, component: str) -> Path:
    """The file of the FMU ``fmu``: the first of :func:`fmu_places` that exists.

    Raises
    ------
    AssemblyError
        Naming every place looked in, the closest FMU file name there, and
        ``--fmu-dir``.
    """
    if assembly.fmu_dir_given and not Path(assembly.fmu_dir).is_dir():
        raise AssemblyError(f"{assembly.fmu_dir_origin}: {assembly.fmu_dir} is not a folder")
    places = fmu_places(assembly, fmu)
    for path, _ in places:
        if path.is_file():
            return path
    from orchestrator import resources

    first = places[0][0]
    names = sorted({p.name for path, _ in places if path.parent.is_dir()
                    for p in path.parent.glob("*.fmu")})
    looked = "; ".join(f"{path.parent} ({what})" for path, what in places)
    packaged = resources.fmu_dir()
    if len(places) == 1 and len(Path(fmu).parts) == 1 and packaged.is_dir():
        own = sorted(p.name for p in packaged.glob("*.fmu"))
        looked += f"; not among quadfmu's packaged FMUs in {packaged} ({', '.join(own)})"
        names = sorted({*names, *own})
    raise AssemblyError(
        f"component {component!r}: FMU file not found: {first}; looked in: {looked}"
        f"{_suggest(Path(fmu).name, names)}; --fmu-dir DIR names the folder of the FMUs"
    )


def _info_or_error(path: Path, component: str) -> FMUInfo:
    try:
        return fmu_info(path)
    except FileNotFoundError:
        folder = path.parent
        names = [p.name for p in folder.glob("*.fmu")] if folder.is_dir() else []
        raise AssemblyError(
            f"component {component!r}: FMU file not found: {path}{_suggest(path.name, names)}"
        ) from None
    except FMUFormatError as exc:
        raise AssemblyError(f"component {component!r}: {exc}") from None


def fmu_build(path: Path) -> str | None:
    """The build an FMU comes from: the ``bundle`` digest of its quadfmu ``Timing``
    annotation (one digest for every FMU of one ``quadfmu build``), None for an FMU
    without one (anybody else's)."""
    import zipfile
    from xml.etree import ElementTree

    try:
        with zipfile.ZipFile(path) as z:
            root = ElementTree.fromstring(z.read("modelDescription.xml"))
    except (OSError, KeyError, zipfile.BadZipFile, ElementTree.ParseError):
        return None
    for tool in root.findall("VendorAnnotations/Tool"):
        if tool.get("name") == "quadfmu":
            for timing in tool.findall("Timing"):
                if timing.get("bundle"):
                    return timing.get("bundle")
    return None


def _check_builds(assembly: Assembly, infos: Mapping[str, FMUInfo]) -> None:
    """Refuse FMUs of different quadfmu builds found in different places of the look-up
    (:func:`fmu_places`): an FMU missing from the assembly's folder filled in from the
    packaged ones, of another build than those found there; naming both files."""
    packaged = {c.name for c in assembly.components
                if len(fmu_places(assembly, c.fmu)) > 1
                and Path(infos[c.name].path) == fmu_places(assembly, c.fmu)[1][0]}
    if not packaged:
        return
    found = [(comp, Path(info.path), fmu_build(Path(info.path)), comp in packaged)
             for comp, info in infos.items()]
    found = [f for f in found if f[2] is not None]
    clash = next(((a, b) for a in found for b in found
                  if a[3] and not b[3] and a[2] != b[2]), None)
    if clash is not None:
        (c1, p1, b1, _), (c2, p2, b2, _) = clash
        where = assembly.fmu_dir_origin or "the assembly's fmu_dir"
        raise AssemblyError(
            f"FMUs of different builds: component {c2!r} flies {p2} (build {b2[:12]}, "
            f"found in {where}), "
            f"component {c1!r} flies {p1} (build {b1[:12]}, quadfmu's packaged FMUs, "
            f"since {p1.name} is not in {assembly.fmu_dir}); put every FMU in one folder "
            f"(--fmu-dir DIR) or rebuild them together (quadfmu build --out DIR)"
        )


def _port(info: FMUInfo, comp: str, var: str, causality: str, where: str) -> None:
    variable = info.variables.get(var)
    file = info.path.name
    if variable is None:
        raise AssemblyError(
            f"{where}: component {comp!r} ({file}) has no {causality} {var!r}"
            f"{_suggest(var, info.names(causality))}"
        )
    if variable.causality != causality:
        raise AssemblyError(
            f"{where}: {comp}.{var} is an {variable.causality}, not an {causality} "
            f"(a connection runs from an output to an input)"
        )


def _check_order(assembly: Assembly) -> tuple[str, ...]:
    names = assembly.component_names
    order = assembly.experiment.order
    if not order:
        if assembly.experiment.ordering == "gauss-seidel":
            raise AssemblyError(
                "[experiment]: gauss-seidel needs an 'order' listing every component once"
            )
        return names
    for name in order:
        if name not in names:
            raise AssemblyError(
                f"[experiment] order: no component {name!r}{_suggest(name, names)}"
            )
    dupes = sorted({n for n in order if order.count(n) > 1})
    if dupes:
        raise AssemblyError(f"[experiment] order: {', '.join(dupes)} listed more than once")
    missing = [n for n in names if n not in order]
    if missing:
        raise AssemblyError(f"[experiment] order: missing {', '.join(missing)}")
    return tuple(order)


def is_glob(pattern: str) -> bool:
    """Whether a record pattern is a glob: it holds ``*`` or ``?`` (else it is literal)."""
    return "*" in pattern or "?" in pattern


def _matches(pattern: str, name: str) -> bool:
    return fnmatch.fnmatchcase(name, pattern) if is_glob(pattern) else name == pattern


def _record_pattern(pattern: str, names, infos) -> list[tuple[str, str]]:
    comp_pat, _, var_pat = pattern.partition(".")
    comps = [c for c in names if _matches(comp_pat, c)]
    if not comps:
        raise AssemblyError(
            f"[record] {pattern!r}: no component {comp_pat!r}{_suggest(comp_pat, names)}"
        )
    found = [(c, o) for c in comps for o in infos[c].outputs if _matches(var_pat, o)]
    if found:
        return found
    info = infos[comps[0]]
    variable = info.variables.get(var_pat)
    if variable is not None and not is_glob(var_pat):
        raise AssemblyError(
            f"[record] {pattern!r}: {comps[0]}.{var_pat} is a {variable.type} "
            f"{variable.causality}, not an output; only outputs are recorded"
        )
    rule = " (a glob)" if is_glob(var_pat) else " (a name without '*' or '?' is literal)"
    raise AssemblyError(
        f"[record] {pattern!r}: component {comps[0]!r} has no output {var_pat!r}"
        f"{_suggest(var_pat, info.outputs)}{rule}"
    )


def _record_columns(
    assembly: Assembly, infos: Mapping[str, FMUInfo]
) -> tuple[tuple[str, str], ...]:
    names = assembly.component_names
    if assembly.record is None:
        return tuple((c, o) for c in names for o in infos[c].outputs)
    columns: dict[tuple[str, str], None] = {}
    for pattern in assembly.record:
        for column in _record_pattern(pattern, names, infos):
            columns[column] = None
    return tuple(columns)


def _default_initial(var) -> str:
    """FMI 2.0's default ``initial`` of a variable that states none."""
    if var.causality == "parameter" or var.variability == "constant":
        return "exact"
    return "calculated"


#: The rule of start values, quoted in refusals.
START_RULE = ("before initialisation a host may set parameters, variables with "
              "initial='exact' or 'approx', and inputs (FMI 2.0)")


_ELEMENT = re.compile(r"(?P<base>.+)\[(?P<index>[0-9]+(?:,[0-9]+)*)\]")


def _array_elements(info: FMUInfo, base: str) -> tuple[str, ...]:
    """The FMU's variables ``base[i]`` / ``base[i,j]``, in declaration order."""
    out = []
    for name in info.variables:
        m = _ELEMENT.fullmatch(name)
        if m and m.group("base") == base:
            out.append(name)
    return tuple(out)


def _shape(names: Sequence[str]) -> str:
    indices = [tuple(int(i) for i in _ELEMENT.fullmatch(n).group("index").split(","))
               for n in names]
    dims = {len(i) for i in indices}
    if len(dims) != 1:
        return f"{len(names)} elements"
    return "x".join(str(max(i[d] for i in indices)) for d in range(dims.pop()))


def _check_arrays(comp: Component, info: FMUInfo, where: str) -> None:
    """A start value given as a list must give every element of the FMU's array, in its
    shape (a shorter, longer or ragged list would be applied in part)."""
    for base, given in comp.arrays.items():
        origin = comp.origins.get(given[0], "") if given else ""
        label = f"{origin}: " if origin else ""
        elements = _array_elements(info, base)
        if not elements:
            var = info.variables.get(base)
            if var is not None:
                raise AssemblyError(
                    f"{where}: {label}{base!r} is a scalar {var.type}, got a list of "
                    f"{len(given)} values; give it one value")
            raise AssemblyError(
                f"{where}: {label}no array parameter {base!r}"
                f"{_suggest(base, info.variables)}")
        if set(given) != set(elements):
            missing = [n for n in elements if n not in given]
            extra = [n for n in given if n not in elements]
            detail = []
            if missing:
                detail.append(f"missing {', '.join(missing[:4])}"
                              f"{' ...' if len(missing) > 4 else ''}")
            if extra:
                detail.append(f"not in the FMU {', '.join(extra[:4])}"
                              f"{' ...' if len(extra) > 4 else ''}")
            raise AssemblyError(
                f"{where}: {label}{base!r} is {_shape(elements)} ({len(elements)} "
                f"elements) in the FMU, but the value gives {len(given)} element(s) "
                f"({'; '.join(detail)}); an array value must give every element, in its "
                "shape")


def _check_range(var, value, shown: str, where: str) -> None:
    if var.type not in ("Real", "Integer", "Enumeration") or isinstance(value, str):
        return
    if var.type == "Real" and not math.isfinite(value):
        raise AssemblyError(f"{where}: {shown}: a Real start value must be finite")
    low, high = var.min, var.max
    if (low is not None and value < low) or (high is not None and value > high):
        lo = "-inf" if low is None else repr(low)
        hi = "inf" if high is None else repr(high)
        bounds = f"[{lo}, {hi}]"
        raise AssemblyError(
            f"{where}: {shown}: out of the variable's declared range {bounds} (min/max in "
            "modelDescription.xml)")


def _start_values(comp: Component, info: FMUInfo) -> Mapping[str, ParamValue]:
    where = f"component {comp.name!r} ({info.path.name})"
    _check_arrays(comp, info, where)
    converted = {}
    for pname, value in comp.parameters.items():
        origin = comp.origins.get(pname)
        shown = f"{origin}={value!r}" if origin else f"{pname!r} = {value!r}"
        var = info.variables.get(pname)
        if var is None:
            label = f"{origin}: " if origin else ""
            raise AssemblyError(
                f"{where}: {label}no parameter {pname!r}{_suggest(pname, info.variables)}"
            )
        initial = var.initial or _default_initial(var)
        settable = var.variability != "constant" and (
            var.causality in ("parameter", "input") or initial in ("exact", "approx"))
        if not settable or var.causality == "independent":
            raise AssemblyError(
                f"{where}: {shown}: {pname!r} is a {var.variability} "
                f"{var.causality} with initial={initial!r}, which cannot be given a start "
                f"value; {START_RULE}"
            )
        try:
            converted[pname] = coerce_value(var, value)
        except TypeError as exc:
            rule = ""
            if isinstance(value, str) and var.type in ("Real", "Integer", "Enumeration"):
                rule = (f"; {var.type} values are decimal numbers (e.g. 1.6, 16, 2e-3; no "
                        "'_', no hex)")
            raise AssemblyError(f"{where}: {shown}: start value {exc}{rule}") from None
        _check_range(var, converted[pname], shown, where)
    return MappingProxyType(converted)


def _alike(kind: str) -> str:
    return "Integer" if kind == "Enumeration" else kind


def _check_link(link: Link, infos: Mapping[str, FMUInfo], names) -> None:
    where = f"connection {link.source} -> {link.target} ({link.output!r}->{link.input!r})"
    for end in (link.source, link.target):
        if end not in infos:
            raise AssemblyError(f"{where}: no component {end!r}{_suggest(end, names)}")
    if link.source == link.target:
        raise AssemblyError(
            f"{where}: {link.source}.{link.output} feeds an input of its own component; a "
            "connection joins two components (feed a value back inside the FMU, or "
            "through another component)")
    _port(infos[link.source], link.source, link.output, "output", where)
    _port(infos[link.target], link.target, link.input, "input", where)
    out_type = infos[link.source].variables[link.output].type
    in_type = infos[link.target].variables[link.input].type
    if _alike(out_type) != _alike(in_type):
        raise AssemblyError(
            f"{where}: type mismatch: {link.source}.{link.output} is {out_type}, "
            f"{link.target}.{link.input} is {in_type} (a connection joins like types; "
            "Enumeration and Integer count as alike)"
        )


def _sources(assembly: Assembly, infos: Mapping[str, FMUInfo]):
    names = assembly.component_names
    sources: dict[str, dict[str, tuple[str, str]]] = {n: {} for n in names}
    for link in assembly.links():
        _check_link(link, infos, names)
        previous = sources[link.target].get(link.input)
        if previous is not None:
            raise AssemblyError(
                f"input {link.target}.{link.input} is connected twice: from "
                f"{previous[0]}.{previous[1]} and from {link.source}.{link.output}"
            )
        sources[link.target][link.input] = (link.source, link.output)
    return sources


def _resolve_experiment(assembly: Assembly, infos: Mapping[str, FMUInfo]) -> Experiment:
    """Fill ``t_end`` and ``step`` from the FMUs' DefaultExperiment where absent."""
    exp = assembly.experiment
    changes = {}
    for key, attr, label in (("t_end", "stop", "stopTime"), ("step", "step", "stepSize")):
        if getattr(exp, key) is not None:
            continue
        given = {n: getattr(i.default_experiment, attr) for n, i in infos.items()
                 if i.default_experiment is not None
                 and getattr(i.default_experiment, attr) is not None}
        if not given:
            raise AssemblyError(
                f"[experiment]: no {key!r}: the assembly gives none and no FMU's "
                f"DefaultExperiment has a {label}; state {key} in [experiment]"
            )
        if len(set(given.values())) > 1:
            listed = ", ".join(f"{n} ({infos[n].path.name}) {v!r}" for n, v in given.items())
            raise AssemblyError(
                f"[experiment]: no {key!r}, and the FMUs' DefaultExperiment {label} "
                f"disagree: {listed}; state {key} in [experiment]"
            )
        changes[key] = next(iter(given.values()))
    return dataclasses.replace(exp, **changes) if changes else exp


def _check_timing(assembly: Assembly) -> tuple[float, float, int]:
    t0, h, n_steps = time_grid(assembly.experiment)
    for comp in assembly.components:
        if isinstance(comp.every, bool) or not isinstance(comp.every, int) or comp.every < 1:
            raise AssemblyError(f"component {comp.name!r}: every = {comp.every!r}: 'every' "
                                "must be an integer >= 1")
        if n_steps % comp.every:
            raise AssemblyError(
                f"component {comp.name!r}: every = {comp.every}, but the run has {n_steps} "
                "steps, not a multiple of it"
            )
    return t0, h, n_steps


def _feedthrough(assembly, infos, sources, outputs) -> dict[str, dict[str, tuple[str, ...]]]:
    result: dict[str, dict[str, tuple[str, ...]]] = {}
    for comp in assembly.components:
        if not comp.feedthrough:
            continue
        connected = sources[comp.name]
        per_output = {}
        for out in outputs[comp.name]:
            deps = tuple(i for i in infos[comp.name].feedthrough(out) if i in connected)
            if deps:
                per_output[out] = deps
        if per_output:
            result[comp.name] = per_output
    return result


def check_assembly(assembly: Assembly) -> CheckedAssembly:
    """Check an assembly against its FMUs' model descriptions (nothing is instantiated).

    Parameters
    ----------
    assembly : Assembly

    Returns
    -------
    CheckedAssembly

    Raises
    ------
    AssemblyError
        Naming the assembly's file (when it came from one), the component and the
        variable, with the closest name when one exists.
    """
    try:
        return _check(assembly)
    except AssemblyError as e:
        where = str(assembly.source) if assembly.source is not None else None
        if where is None or where in str(e) or Path(where).name in str(e):
            raise
        raise AssemblyError(f"{where}: {e}") from None


def _check(assembly: Assembly) -> CheckedAssembly:
    names = assembly.component_names
    if len(set(names)) != len(names):
        raise AssemblyError(f"assembly {assembly.name!r}: duplicate component names")
    infos = {c.name: _info_or_error(locate_fmu(assembly, c.fmu, c.name), c.name)
             for c in assembly.components}
    _check_builds(assembly, infos)
    parameters = {c.name: _start_values(c, infos[c.name]) for c in assembly.components}
    sources = _sources(assembly, infos)
    order = _check_order(assembly)
    assembly = dataclasses.replace(assembly, experiment=_resolve_experiment(assembly, infos))
    t0, h, n_steps = _check_timing(assembly)
    columns = _record_columns(assembly, infos)
    needed: dict[str, set[str]] = {n: set() for n in names}
    for target in sources.values():
        for src, out in target.values():
            needed[src].add(out)
    for comp, out in columns:
        needed[comp].add(out)
    outputs = {n: tuple(o for o in infos[n].outputs if o in needed[n]) for n in names}
    feedthrough = _feedthrough(assembly, infos, sources, outputs)
    loop = find_loop(feedthrough, sources)
    if loop:
        raise AssemblyError(f"assembly {assembly.name!r}: {format_loop(loop)}")
    return CheckedAssembly(
        assembly=assembly,
        infos=MappingProxyType(infos),
        parameters=MappingProxyType(parameters),
        order=order,
        sources=MappingProxyType({
            n: tuple((i, *sources[n][i]) for i in infos[n].inputs if i in sources[n])
            for n in names
        }),
        outputs=MappingProxyType(outputs),
        columns=columns,
        t_start=t0,
        step=h,
        n_steps=n_steps,
        feedthrough=MappingProxyType({c: MappingProxyType(v) for c, v in feedthrough.items()}),
        init_propagation=propagation(feedthrough, sources, order, every_input=True),
        step_propagation=propagation(feedthrough, sources, order, every_input=False),
    )


# ---------------------------------------------------------------------------------------
# Writing
# ---------------------------------------------------------------------------------------


def _toml_key(key: str) -> str:
    return key if _BARE_KEY.fullmatch(key) else json.dumps(key, ensure_ascii=False)


def _toml_value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        text = repr(value)  # shortest round trip; 'inf', '-inf', 'nan' are TOML too
        return text if any(c in text for c in ".en") else text + ".0"
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} to TOML")


def _relative_dir(folder: Path, base: Path) -> str:
    try:
        return Path(os.path.relpath(folder, base)).as_posix()
    except ValueError:  # another drive on Windows
        return folder.as_posix()


def dumps_assembly(assembly: Assembly, base_dir: str | os.PathLike = ".") -> str:
    """Return the TOML text of an assembly (``fmu_dir`` relative to ``base_dir``)."""
    exp = assembly.experiment
    fmu_dir = _relative_dir(Path(assembly.fmu_dir).resolve(), Path(base_dir).resolve())
    lines = [
        f"name = {_toml_value(assembly.name)}",
        f"description = {_toml_value(assembly.description)}",
        f"fmu_dir = {_toml_value(fmu_dir)}",
        "",
        "[experiment]",
        *([f"step = {_toml_value(exp.step)}"] if exp.step is not None else []),
        *([f"t_end = {_toml_value(exp.t_end)}"] if exp.t_end is not None else []),
        f"t_start = {_toml_value(exp.t_start)}",
        f"ordering = {_toml_value(exp.ordering)}",
    ]
    if exp.order:
        lines.append(f"order = {_toml_value(list(exp.order))}")
    for comp in assembly.components:
        lines += ["", f"[components.{comp.name}]", f"fmu = {_toml_value(comp.fmu)}"]
        if comp.role:
            lines.append(f"role = {_toml_value(comp.role)}")
        lines.append(f"every = {comp.every}")
        if not comp.feedthrough:
            lines.append("feedthrough = false")
        if comp.description:
            lines.append(f"description = {_toml_value(comp.description)}")
        if comp.parameters:
            lines += ["", f"[components.{comp.name}.parameters]"]
            lines += [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in comp.parameters.items()]
    for conn in assembly.connections:
        signals = [o if o == i else f"{o}->{i}" for o, i in conn.signals]
        lines += [
            "",
            "[[connections]]",
            f"from = {_toml_value(conn.source)}",
            f"to = {_toml_value(conn.target)}",
            f"signals = {_toml_value(signals)}",
        ]
    if assembly.record is not None:
        lines += ["", "[record]", f"signals = {_toml_value(list(assembly.record))}"]
    return "\n".join(lines) + "\n"


def write_assembly(assembly: Assembly, path: str | os.PathLike) -> Path:
    """Write an assembly as TOML, atomically (temporary file, then ``os.replace``).

    ``fmu_dir`` is written relative to the new file's folder, so that the file reads
    back to an equal :class:`Assembly`.

    Returns
    -------
    Path
        The file written.
    """
    path = Path(path)
    text = dumps_assembly(assembly, base_dir=path.parent)
    tomllib.loads(text)  # never write a file we cannot read back
    atomic_write(path, text)
    return path
