"""From a study to its runs: checks against the FMUs, nominal values, one spec per run.

Everything here runs on the client, before any cluster starts: a study that names a
parameter its FMU lacks, a swap the assembly cannot make or a ``t_end`` off the step
grid is refused with a :class:`~orchestrator.study.sweep.model.StudyError`.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

from orchestrator.cosim import assembly as asm
from orchestrator.cosim.load import load_assembly
from orchestrator.study.common import swap_roles
from orchestrator.study.sweep.model import Study, StudyError
from orchestrator.study.sweep.sampling import Element, applied, draw_sample

__all__ = ["NOMINAL_DRAW", "Plan", "RunSpec", "VariantPlan", "make_plan", "run_id"]

#: The draw number of the nominal flight of each variant (``nominal = true``).
NOMINAL_DRAW = -1


def run_id(draw: int, variant: str) -> str:
    """The stable id of a run: ``d000042-asmc-paper``, ``nominal-asmc-paper``."""
    return f"nominal-{variant}" if draw == NOMINAL_DRAW else f"d{draw:06d}-{variant}"


@dataclass(frozen=True)
class RunSpec:
    """One run, picklable, self-contained (no path of the client's filesystem is read).

    Attributes
    ----------
    run_id : str
    draw : int
    variant : str
    assembly_toml : str
        The variant's assembly (swaps, fixed and variant overrides, ``t_end``) as TOML.
    fmus : tuple of (str, str, str)
        (component, FMU file name, sha256 of its bytes): the worker's cached copy.
    params : tuple of (str, object)
        This draw's overrides (applied values and noise seeds).
    """

    run_id: str
    draw: int
    variant: str
    assembly_toml: str
    fmus: tuple[tuple[str, str, str], ...]
    params: tuple[tuple[str, object], ...]


@dataclass(frozen=True)
class VariantPlan:
    """A variant resolved against its FMUs.

    Attributes
    ----------
    name : str
    assembly_toml : str
    fmus : tuple of (str, str, str)
    nominal : tuple of (str, float)
        Nominal value of every uncertain element (and noise seed) in this variant.
    """

    name: str
    assembly_toml: str
    fmus: tuple[tuple[str, str, str], ...]
    nominal: tuple[tuple[str, object], ...]


@dataclass(frozen=True)
class Plan:
    """A study's runs and what the workers need.

    Attributes
    ----------
    study : Study
    elements : tuple of Element
    variants : tuple of VariantPlan
    files : dict
        sha256 to (file name, bytes) of every FMU the runs use.
    """

    study: Study
    elements: tuple[Element, ...]
    variants: tuple[VariantPlan, ...]
    files: dict

    @property
    def columns(self) -> tuple[str, ...]:
        """The sampled columns of a row: elements, then noise seeds."""
        return tuple(e.column for e in self.elements) + self.study.noise_seeds

    def draws(self) -> list[int]:
        """Draw numbers in order (the nominal draw first when asked for)."""
        first = [NOMINAL_DRAW] if self.study.nominal else []
        return first + list(range(self.study.n_draws))

    def specs(self) -> list[RunSpec]:
        """Every run, sorted by draw then variant order."""
        return [self.spec(d, v) for d in self.draws() for v in self.variants]

    def spec(self, draw: int, variant: VariantPlan) -> RunSpec:
        """The run of one draw and one variant."""
        if draw == NOMINAL_DRAW:
            params = variant.nominal
        else:
            params = applied(draw_sample(self.study, self.elements, draw), self.elements,
                             dict(variant.nominal))
        return RunSpec(run_id(draw, variant.name), draw, variant.name, variant.assembly_toml,
                       variant.fmus, params)

    def find(self, rid: str) -> RunSpec | None:
        """The spec of a run id (None when the study has no such run)."""
        for v in self.variants:
            for d in self.draws():
                if run_id(d, v.name) == rid:
                    return self.spec(d, v)
        return None


def _start(info, name):
    var = info.variables[name]
    if var.start is None:
        return 0.0
    if var.type in ("Integer", "Enumeration"):
        return int(var.start)
    return float(var.start)


def _elements(study: Study, checked: asm.CheckedAssembly) -> tuple[Element, ...]:
    out = []
    for i, u in enumerate(study.uncertain):
        key = f"uncertain[{i}].param"
        comp, _, pname = u.param.partition(".")
        if comp not in checked.infos:
            raise StudyError(study.source, key, u.param,
                             f"the assembly has no component {comp!r}")
        info = checked.infos[comp]
        params = info.parameters
        if pname in params:
            names = [pname]
        else:
            names = [n for n in params if n.startswith(f"{pname}[")]
        if not names:
            raise StudyError(study.source, key, u.param,
                             f"must name a parameter of {info.path.name} (or an array of them)")
        for n in names:
            var = info.variables[n]
            ok = var.type == "Real" or (u.dist == "grid" and u.mode == "absolute" and all(
                float(x).is_integer() for x in u.arg("values")))
            if not ok:
                raise StudyError(study.source, key, u.param,
                                 f"{n} is {var.type}: only Real parameters take sampled values")
            out.append(Element(f"{comp}.{n}", u, i))
    return tuple(out)


def _variant(study: Study, base: asm.Assembly, index: int, files: dict):
    v = study.variants[index]
    where = f"variants[{index}]"
    try:
        a = swap_roles(base, v.position, v.attitude)
    except (ValueError, asm.AssemblyError) as exc:
        raise StudyError(study.source, f"{where}.position/attitude",
                         (v.position, v.attitude), str(exc)) from None
    for key, pairs in (("set", study.fixed), (f"{where}.set", v.params)):
        try:
            a = a.with_parameters(dict(pairs))
            asm.check_assembly(a)
        except asm.AssemblyError as exc:
            raise StudyError(study.source, key, dict(pairs), str(exc)) from None
    if study.t_end is not None:
        try:
            a = a.with_experiment(t_end=study.t_end)
            asm.time_grid(a.experiment)
        except asm.AssemblyError as exc:
            raise StudyError(study.source, "t_end", study.t_end, str(exc)) from None
    checked = asm.check_assembly(a)
    fmus = []
    for comp in a.components:
        path = Path(checked.infos[comp.name].path)
        raw = path.read_bytes()
        digest = hashlib.sha256(raw).hexdigest()
        files[digest] = (path.name, raw)
        fmus.append((comp.name, path.name, digest))
    return a, checked, tuple(fmus)


def make_plan(study: Study) -> Plan:
    """Check a study against its assembly and FMUs and lay out its runs.

    Raises
    ------
    StudyError
        Naming the key of the study file at fault.
    """
    try:
        base = load_assembly(study.assembly, fmu_dir=study.fmu_dir, check=False)
        asm.check_assembly(base)
    except asm.AssemblyError as exc:
        raise StudyError(study.source, "assembly", study.assembly, str(exc)) from None
    files: dict = {}
    elements = None
    variants = []
    for i, v in enumerate(study.variants):
        a, checked, fmus = _variant(study, base, i, files)
        els = _elements(study, checked)
        if elements is None:
            elements = els
        elif [e.column for e in els] != [e.column for e in elements]:
            raise StudyError(study.source, f"variants[{i}]", v.name,
                             "its FMUs expand the uncertain arrays to other elements")
        nominal = []
        for col in [e.column for e in els] + list(study.noise_seeds):
            comp, _, pname = col.partition(".")
            info = checked.infos.get(comp)
            if info is None or pname not in info.parameters:
                raise StudyError(study.source, "noise.seeds", col,
                                 f"must name a parameter of variant {v.name!r}'s FMUs")
            if col in study.noise_seeds and info.variables[pname].type != "Integer":
                raise StudyError(study.source, "noise.seeds", col, "must be an Integer parameter")
            given = checked.parameters[comp]
            nominal.append((col, given[pname] if pname in given else _start(info, pname)))
        text = asm.dumps_assembly(a, base_dir=Path(study.assembly).parent)
        variants.append(VariantPlan(v.name, text, fmus, tuple(nominal)))
    return Plan(study, elements or (), tuple(variants), files)
