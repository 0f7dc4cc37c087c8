"""Checking an assembly against its FMUs' model descriptions, before anything is
instantiated: :func:`check_assembly` resolves it into the :class:`CheckedAssembly` that
the master runs.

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
"""

from __future__ import annotations

import dataclasses
import fnmatch
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

from orchestrator.cosim.description.model import FMUInfo
from orchestrator.cosim.system.errors import AssemblyError, suggest
from orchestrator.cosim.system.graph import PortOp, find_loop, format_loop, propagation
from orchestrator.cosim.system.lookup import component_info, fmu_build, fmu_places, locate_fmu
from orchestrator.cosim.system.model import Assembly, Experiment, Link, ParamValue, frozen_map
from orchestrator.cosim.system.start_values import start_values

__all__ = ["CheckedAssembly", "check_assembly", "is_glob", "time_grid"]

_GRID_TOLERANCE = 1e-9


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
        default_factory=frozen_map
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
            f"{suggest(var, info.names(causality))}"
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
                f"[experiment] order: no component {name!r}{suggest(name, names)}"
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
            f"[record] {pattern!r}: no component {comp_pat!r}{suggest(comp_pat, names)}"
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
        f"{suggest(var_pat, info.outputs)}{rule}"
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


def _alike(kind: str) -> str:
    return "Integer" if kind == "Enumeration" else kind


def _check_link(link: Link, infos: Mapping[str, FMUInfo], names) -> None:
    where = f"connection {link.source} -> {link.target} ({link.output!r}->{link.input!r})"
    for end in (link.source, link.target):
        if end not in infos:
            raise AssemblyError(f"{where}: no component {end!r}{suggest(end, names)}")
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
    infos = {c.name: component_info(locate_fmu(assembly, c.fmu, c.name), c.name)
             for c in assembly.components}
    _check_builds(assembly, infos)
    parameters = {c.name: start_values(c, infos[c.name]) for c in assembly.components}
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
