"""What every experiment needs: a flight as one call, and independent flights in parallel.

A flight is one master run of an assembly with overrides. Independent flights run
in separate processes (docs/tools.md, Parallel runs: pythonfmu FMUs in threads are
serialised by the GIL), one co-simulation per process at a time; results come back in
job order, so a parallel study gives the same numbers as a serial one.

The FMUs a role swaps in (:data:`POSITION_FMUS`, :data:`ATTITUDE_FMUS`) come from the
catalogue, :mod:`orchestrator.fmubuild.catalogue`.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from dataclasses import InitVar, dataclass, field
from pathlib import Path

from orchestrator import resources
from orchestrator.fmubuild.catalogue import ATTITUDE_FMUS, POSITION_FMUS

#: the top of the checkout this code runs from, or None for an installed copy (a wheel):
#: the verbs that rewrite files of the source tree refuse then (orchestrator.resources)
CHECKOUT = resources.checkout()
#: the checkout's top (an installed copy: the folder that holds ``orchestrator/``); read
#: files through :mod:`orchestrator.resources`, which knows where an installed copy has them
REPO = CHECKOUT if CHECKOUT is not None else Path(__file__).resolve().parents[2]

#: the paper's attitude measurement noise (Fig. 7: variance 2.5e-5 rad², std 0.005 rad),
#: the one source of the noisy case of every study; the plant's own ``noise_std`` default
#: is 0 (noise off, the nominal scenario)
PAPER_NOISE_STD = 0.005
#: the packaged assemblies (``assemblies/`` of a checkout, or the wheel's copy)
ASSEMBLIES = resources.data_dir("assemblies")
PAPER_ASSEMBLY = ASSEMBLIES / "paper.toml"
#: quadfmu's own FMUs (``fmus/`` of a checkout, or the wheel's copy)
FMU_DIR = resources.fmu_dir()


@dataclass(frozen=True)
class Flight:
    """One run: an assembly, controller choices and overrides (all picklable).

    Attributes
    ----------
    assembly : str
        Path of the assembly file.
    position, attitude : str or None
        Keys of :data:`POSITION_FMUS` / :data:`ATTITUDE_FMUS`; None keeps the file's.
    params : Mapping
        ``{"component.parameter": value}`` applied after the swap.
    t_end, step : float or None
        End time and communication step h, s (None: the assembly's).
    ordering : str or None
    fmu_dir : str or None
    record : tuple of str or None
    label : str
        Free text carried along (for tables and progress lines).

    The overrides reach the master as one run request (:meth:`request`, a
    :class:`~orchestrator.cosim.master.RunOptions`). ``dt=`` is a deprecated alias of
    ``step=`` (DeprecationWarning), as in ``RunOptions``.
    """

    assembly: str = str(PAPER_ASSEMBLY)
    position: str | None = None
    attitude: str | None = None
    params: Mapping = field(default_factory=dict)
    t_end: float | None = None
    step: float | None = None
    ordering: str | None = None
    fmu_dir: str | None = None
    record: tuple | None = None
    label: str = ""
    dt: InitVar[float | None] = None

    def __post_init__(self, dt):
        if dt is not None:
            from orchestrator.cosim.master import step_alias

            object.__setattr__(self, "step", step_alias(self.step, dt, "Flight"))

    def request(self, progress: bool = False):
        """The run request of this flight (the FMU folder is the assembly's, applied by
        :func:`build_assembly`)."""
        from orchestrator.cosim.master import RunOptions

        return RunOptions(params=dict(self.params) or None, t_end=self.t_end, step=self.step,
                          ordering=self.ordering, record=self.record, progress=progress)


def role_ports(role: str) -> tuple[tuple[str, ...], tuple[str, ...], dict]:
    """The ports every controller of ``role`` keeps (docs/ports.md, Roles and ports):
    ``(inputs, outputs, {port: unit})``.

    Read from the model descriptions of our own FMUs of the role (the ports they all have,
    in declaration order), not from ``controller_fmu``: this process must not import the
    packages bundled into the FMUs (docs/tools.md, Shared interpreter).
    """
    from orchestrator.cosim.description.model import fmu_info
    from orchestrator.fmubuild.catalogue import FMUS

    infos = [fmu_info(FMU_DIR / s.file_name) for s in FMUS if s.role == role]
    if not infos:
        raise ValueError(f"no FMU of role {role!r} in the catalogue")
    first = infos[0].variables

    def common(causality):
        return tuple(n for n, v in first.items() if v.causality == causality and all(
            n in i.variables and i.variables[n].causality == causality for i in infos[1:]))

    inputs, outputs = common("input"), common("output")
    return inputs, outputs, {n: first[n].unit or "" for n in (*inputs, *outputs)}


def check_role_fmu(role: str, path: str | Path, flag: str | None = None) -> Path:
    """The absolute path of an FMU file that can play ``role``; ValueError otherwise.

    The FMU must have every port of the role (:func:`role_ports`): each input a Real input,
    each output a Real output, and a declared unit, if any, the role's. The message names
    the flag, the file and every port that is missing or wrong. Nothing is instantiated.
    """
    from orchestrator.cosim.description.model import FMUFormatError, fmu_info

    flag = flag or f"--{role}"
    p = Path(path).expanduser()
    if not p.is_file():
        what = "is a folder" if p.is_dir() else "does not exist"
        raise ValueError(f"{flag} {path}: {p.resolve()} {what}; give a key "
                         f"({', '.join(sorted(_TABLES[role]))}) or the path of an .fmu file")
    try:
        info = fmu_info(p)
    except (FMUFormatError, OSError) as e:
        raise ValueError(f"{flag} {path}: not a readable FMU: {e}") from None
    inputs, outputs, units = role_ports(role)
    problems = []
    for causality, names in (("input", inputs), ("output", outputs)):
        missing = [n for n in names if n not in info.variables]
        if missing:
            problems.append(f"{causality}s missing: {' '.join(missing)}")
        for n in names:
            var = info.variables.get(n)
            if var is None:
                continue
            if var.causality != causality:
                problems.append(f"{n} is {var.causality!r}, not an {causality}")
            elif var.type != "Real":
                problems.append(f"{n} is {var.type}, not Real")
            elif var.unit and var.unit != units[n]:
                problems.append(f"{n} is in {var.unit}, the role's unit is {units[n]}")
    if problems:
        raise ValueError(f"{flag} {path}: {info.model_name} ({p.resolve()}) cannot play the "
                         f"{role} controller: {'; '.join(problems)} (the {role} role's ports: "
                         f"docs/ports.md)")
    return p.resolve()


def swap_roles(assembly, position=None, attitude=None, warn=None, paths=False):
    """Swap the FMU of the ``position`` / ``attitude`` role (flags override the file).

    Each choice is a key of :data:`POSITION_FMUS` / :data:`ATTITUDE_FMUS`, or, with
    ``paths``, the path of an FMU file that has the role's ports (:func:`check_role_fmu`).
    """
    for role, choice, table in (("position", position, POSITION_FMUS),
                                ("attitude", attitude, ATTITUDE_FMUS)):
        if choice is None:
            continue
        if choice in table:
            fmu = table[choice]
        elif paths and (str(choice).endswith(".fmu") or Path(choice).exists()):
            fmu = str(check_role_fmu(role, choice))
        else:
            also = " or the path of an .fmu file" if paths else ""
            raise ValueError(f"{role} controller {choice!r}: choose one of "
                             f"{sorted(table)}{also}")
        assembly, dropped = assembly.with_role_fmu(role, fmu)
        for comp, names in dropped.items():
            if names and warn:
                warn(f"{role} {choice}: {comp} does not declare {', '.join(names)}; dropped")
    return assembly


_TABLES = {"position": POSITION_FMUS, "attitude": ATTITUDE_FMUS}


def build_assembly(f: Flight):
    """The Assembly object a Flight describes (checked later by the master)."""
    from orchestrator.cosim.system.load import load_assembly

    a = load_assembly(f.assembly, fmu_dir=f.fmu_dir, check=False)
    return swap_roles(a, f.position, f.attitude)


def fly(f: Flight, progress: bool = False, stop=None):
    """Run one flight; returns the record.

    ``stop`` (a :class:`~orchestrator.cosim.master.StopFlag`, e.g. the CLI's) is read once
    per step; without one nothing stops the flight but its end.

    Raises
    ------
    SimulationError
        When the flight failed (``.result``: the rows recorded).
    Interrupted
        When ``stop`` stopped it.
    """
    from orchestrator.cosim import master

    checked = master.prepare(build_assembly(f), f.request(progress))
    return master.simulate(checked, progress=progress, stop=stop)


def log(msg: str) -> None:
    """Progress lines go to stderr, results to files."""
    print(msg, file=sys.stderr, flush=True)

