"""The assembly model: components, connections, the experiment, and their variants.

:class:`Assembly` is what every reader builds (TOML: :mod:`.toml_reader`; SSP:
:mod:`.ssp_reader`) and every writer and check reads. Its ``with_*`` methods derive
variants and check each field as the TOML reader does (:func:`parse_experiment`,
:func:`parse_record`, :func:`expand_parameter`, which the reader uses too). An FMU file is
found by :mod:`.lookup`.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

from orchestrator.cosim.system.errors import AssemblyError, check_keys, suggest
from orchestrator.cosim.system.lookup import component_info, fmu_places, locate_fmu

__all__ = [
    "COMPONENT_NAME",
    "ORDERINGS",
    "Assembly",
    "AssemblyError",
    "Component",
    "Connection",
    "Experiment",
    "Link",
    "ParamValue",
    "expand_parameter",
    "frozen_map",
    "parse_experiment",
    "parse_record",
]

#: The two stepping schemes.
ORDERINGS = ("gauss-seidel", "jacobi")

ParamValue = float | int | bool | str

#: A component name (and an SSP element name): letters, digits, "_", not a digit first.
COMPONENT_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_EXPERIMENT_KEYS = ("step", "t_end", "t_start", "ordering", "order")
_RECORD_KEYS = ("signals",)


def frozen_map(mapping: Mapping | None = None) -> Mapping:
    """A read-only copy of ``mapping`` (empty for None)."""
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
    parameters: Mapping[str, ParamValue] = field(default_factory=frozen_map)
    description: str = ""
    feedthrough: bool = True
    arrays: Mapping[str, tuple[str, ...]] = field(default_factory=frozen_map, compare=False)
    origins: Mapping[str, str] = field(default_factory=frozen_map, compare=False)

    def __post_init__(self):
        for key in ("parameters", "arrays", "origins"):
            if not isinstance(getattr(self, key), MappingProxyType):
                object.__setattr__(self, key, frozen_map(getattr(self, key)))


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

    Build one with :func:`~orchestrator.cosim.system.load.load_assembly` or
    :func:`~orchestrator.cosim.system.toml_reader.parse_assembly`; derive variants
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
    packaged FMUs when one has that name
    (:func:`~orchestrator.cosim.system.lookup.locate_fmu`; docs/cosim.md, FMU look-up).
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
            f"{suggest(name, self.component_names)}"
        )

    def by_role(self, role: str) -> tuple[Component, ...]:
        """Components whose role is ``role``."""
        return tuple(c for c in self.components if c.role == role)

    def fmu_path(self, name: str) -> Path:
        """Absolute path of the FMU file of component ``name``: the first place of
        :func:`~orchestrator.cosim.system.lookup.fmu_places` that holds it (the first
        place when none does)."""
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
            description by
            :func:`~orchestrator.cosim.system.checks.check_assembly`.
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
            expanded = expand_parameter(param, value, f"{label}{key!r}")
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
        check_keys(changes, _EXPERIMENT_KEYS, "with_experiment")
        clean = {k: v for k, v in changes.items() if v is not None}
        merged = {**dataclasses.asdict(self.experiment), **clean}
        return dataclasses.replace(self, experiment=parse_experiment(merged))

    def with_record(self, signals: Sequence[str] | None) -> Assembly:
        """Replace the record patterns (None: every output of every component)."""
        record = None if signals is None else parse_record({"signals": list(signals)})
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
        info = component_info(locate_fmu(self, fmu, name), name)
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
                f"{suggest(role, roles)}"
            )
        result, dropped = self, {}
        for comp in comps:
            result, dropped[comp.name] = result.with_fmu(comp.name, fmu)
        return result, dropped



# ---------------------------------------------------------------------------------------
# Fields, checked as the TOML reader checks them
# ---------------------------------------------------------------------------------------


def expand_parameter(name: str, value: object, where: str) -> dict[str, ParamValue]:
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


def parse_experiment(table: Mapping) -> Experiment:
    """An :class:`Experiment` from an ``[experiment]`` table (unknown keys refused)."""
    check_keys(table, _EXPERIMENT_KEYS, "[experiment]")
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
            f"{suggest(str(ordering), ORDERINGS)}"
        )
    return Experiment(step=step, t_end=t_end, t_start=t_start, ordering=ordering, order=order)


def parse_record(table: Mapping) -> tuple[str, ...]:
    """The record patterns of a ``[record]`` table (each ``component.variable``)."""
    check_keys(table, _RECORD_KEYS, "[record]")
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
