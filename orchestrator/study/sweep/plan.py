"""From a study to its runs: checks against the FMUs, nominal values, one spec per run.

Everything here runs on the client, before any cluster starts: a study that names a
parameter its FMU lacks, a swap the assembly cannot make or a ``t_end`` off the step
grid is refused with a :class:`~orchestrator.study.sweep.model.StudyError`.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Iterator, Set
from dataclasses import dataclass
from pathlib import Path

from orchestrator.cosim.system.checks import CheckedAssembly, check_assembly, time_grid
from orchestrator.cosim.system.errors import AssemblyError
from orchestrator.cosim.system.load import load_assembly
from orchestrator.cosim.system.model import Assembly
from orchestrator.cosim.system.toml_writer import dumps_assembly
from orchestrator.study.common import swap_roles
from orchestrator.study.sweep.model import Study, StudyError
from orchestrator.study.sweep.sampling import Element, NotFinite, applied, draw_sample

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
    invalid : str
        Why the run cannot fly (a sampled value that is not a finite float): the run is
        a failed row with this reason, and nothing is flown. Empty for a valid run.
    """

    run_id: str
    draw: int
    variant: str
    assembly_toml: str
    fmus: tuple[tuple[str, str, str], ...]
    params: tuple[tuple[str, object], ...]
    invalid: str = ""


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

    def draws(self) -> Iterator[int]:
        """Draw numbers in order (the nominal draw first when asked for), lazily."""
        if self.study.nominal:
            yield NOMINAL_DRAW
        yield from range(self.study.n_draws)

    @property
    def n_runs(self) -> int:
        """How many runs the study has (without laying them out)."""
        return (self.study.n_draws + bool(self.study.nominal)) * len(self.variants)

    def run_ids(self) -> Iterator[str]:
        """Every run id, in the order of :meth:`specs`, lazily."""
        for d in self.draws():
            for v in self.variants:
                yield run_id(d, v.name)

    def specs(self, skip: Set[str] = frozenset()) -> Iterator[RunSpec]:
        """Every run (except the run ids in ``skip``), sorted by draw then variant order.

        A generator: a study of millions of runs is laid out as its runs are submitted,
        one draw's samples at a time (memory bounded by a test, tests/study).
        """
        for d in self.draws():
            for v in self.variants:
                if run_id(d, v.name) not in skip:
                    yield self.spec(d, v)

    def spec(self, draw: int, variant: VariantPlan) -> RunSpec:
        """The run of one draw and one variant."""
        invalid = ""
        if draw == NOMINAL_DRAW:
            params = variant.nominal
        else:
            sample = draw_sample(self.study, self.elements, draw)
            try:
                params = applied(sample, self.elements, dict(variant.nominal))
            except NotFinite as exc:
                params = applied(sample, self.elements, dict(variant.nominal), check=False)
                invalid = str(exc)
        return RunSpec(run_id(draw, variant.name), draw, variant.name, variant.assembly_toml,
                       variant.fmus, params, invalid)

    def locate(self, rid: str) -> tuple[int, VariantPlan] | None:
        """(draw, variant) of a run id (None when the study has no such run), read from
        the id itself: no run is laid out."""
        head, sep, name = str(rid).partition("-")
        if not sep:
            return None
        if head == "nominal":
            draw = NOMINAL_DRAW
            if not self.study.nominal:
                return None
        elif len(head) >= 7 and head[0] == "d" and head[1:].isascii() and head[1:].isdigit():
            draw = int(head[1:])
            if draw >= self.study.n_draws or run_id(draw, name) != rid:
                return None
        else:
            return None
        for v in self.variants:
            if v.name == name:
                return draw, v
        return None

    def find(self, rid: str) -> RunSpec | None:
        """The spec of a run id (None when the study has no such run)."""
        where = self.locate(rid)
        return None if where is None else self.spec(*where)

    def digest(self) -> str:
        """sha256 over the resolved study, each variant's assembly and its FMUs' digests.

        Where the runs execute (``--workers``, ``--scheduler``) is not part of a study.
        ``--resume`` refuses a folder whose recorded digest differs.
        """
        from orchestrator.study.sweep.parse import dumps_study

        doc = {"study": dumps_study(self.study),
               "variants": [[v.name, v.assembly_toml, [list(f) for f in v.fmus]]
                            for v in self.variants]}
        return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()

    def check_first_draw(self) -> None:
        """Apply draw 0 to every variant, so that a study whose samples are not finite
        floats (``exp`` overflowing, a factor out of range) is refused before anything is
        written. A later draw that overflows is a failed run (:attr:`RunSpec.invalid`).

        Raises
        ------
        StudyError
            Naming the uncertain parameter and the rule.
        """
        d = 0
        if self.study.n_draws and self.elements:
            sample = draw_sample(self.study, self.elements, d)
            for v in self.variants:
                try:
                    applied(sample, self.elements, dict(v.nominal))
                except NotFinite as exc:
                    raise StudyError(self.study.source, f"uncertain[{exc.index}].param",
                                     exc.column, f"draw {d} gives it the value {exc.value!r}: "
                                     "the sample must be a finite float (choose the "
                                     "distribution's keys so that it is)") from None


def _start(info, name):
    var = info.variables[name]
    if var.start is None:
        return 0.0
    if var.type in ("Integer", "Enumeration"):
        return int(var.start)
    return float(var.start)


def _elements(study: Study, checked: CheckedAssembly) -> tuple[Element, ...]:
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


def _digest_of(path: Path, files: dict, seen: dict) -> str:
    """sha256 of an FMU file, read once per (path, size, mtime) while planning."""
    st = path.stat()
    key = (str(path), st.st_size, st.st_mtime_ns)
    digest = seen.get(key)
    if digest is None:
        raw = path.read_bytes()
        digest = hashlib.sha256(raw).hexdigest()
        files[digest] = (path.name, raw)
        seen[key] = digest
    return digest


def _variant(study: Study, base: Assembly, index: int, files: dict, seen: dict):
    v = study.variants[index]
    where = f"variants[{index}]"
    try:
        a = swap_roles(base, v.position, v.attitude)
    except (ValueError, AssemblyError) as exc:
        raise StudyError(study.source, f"{where}.position/attitude",
                         (v.position, v.attitude), str(exc)) from None
    staged = []
    for key, pairs in (("set", study.fixed), (f"{where}.set", v.params)):
        try:
            a = a.with_parameters(dict(pairs))
        except AssemblyError as exc:
            raise StudyError(study.source, key, dict(pairs), str(exc)) from None
        staged.append((key, pairs, a))
    if study.t_end is not None:
        try:
            a = a.with_experiment(t_end=study.t_end)
            time_grid(a.experiment)
        except AssemblyError as exc:
            raise StudyError(study.source, "t_end", study.t_end, str(exc)) from None
    try:
        checked = check_assembly(a)  # once per variant (a study may have thousands)
    except AssemblyError as exc:  # which key is at fault: check stage by stage
        for key, pairs, stage in staged:
            try:
                check_assembly(stage)
            except AssemblyError as inner:
                raise StudyError(study.source, key, dict(pairs), str(inner)) from None
        raise StudyError(study.source, "t_end", study.t_end, str(exc)) from None
    fmus = []
    for comp in a.components:
        path = Path(checked.infos[comp.name].path)
        fmus.append((comp.name, path.name, _digest_of(path, files, seen)))
    return a, checked, tuple(fmus)


def make_plan(study: Study, progress: Callable[[int, int], None] | None = None) -> Plan:
    """Check a study against its assembly and FMUs and resolve its variants.

    The runs are not laid out here (:meth:`Plan.specs` yields them). ``progress(done,
    total)`` is called after each variant (a study of thousands of variants takes a
    while to check).

    Raises
    ------
    StudyError
        Naming the key of the study file at fault.
    """
    try:
        base = load_assembly(study.assembly, fmu_dir=study.fmu_dir, check=False)
        check_assembly(base)
    except AssemblyError as exc:
        raise StudyError(study.source, "assembly", study.assembly, str(exc)) from None
    files: dict = {}
    seen: dict = {}
    elements = None
    variants = []
    for i, v in enumerate(study.variants):
        a, checked, fmus = _variant(study, base, i, files, seen)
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
        text = dumps_assembly(a, base_dir=Path(study.assembly).parent)
        variants.append(VariantPlan(v.name, text, fmus, tuple(nominal)))
        if progress is not None:
            progress(i + 1, len(study.variants))
    return Plan(study, elements or (), tuple(variants), files)
