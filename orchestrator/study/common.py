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
from dataclasses import dataclass, field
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
    t_end, dt : float or None
    ordering : str or None
    fmu_dir : str or None
    record : tuple of str or None
    label : str
        Free text carried along (for tables and progress lines).
    """

    assembly: str = str(PAPER_ASSEMBLY)
    position: str | None = None
    attitude: str | None = None
    params: Mapping = field(default_factory=dict)
    t_end: float | None = None
    dt: float | None = None
    ordering: str | None = None
    fmu_dir: str | None = None
    record: tuple | None = None
    label: str = ""


def swap_roles(assembly, position=None, attitude=None, warn=None):
    """Swap the FMU of the ``position`` / ``attitude`` role (flags override the file)."""
    for role, choice, table in (("position", position, POSITION_FMUS),
                                ("attitude", attitude, ATTITUDE_FMUS)):
        if choice is None:
            continue
        if choice not in table:
            raise ValueError(f"{role} controller {choice!r}: choose one of {sorted(table)}")
        assembly, dropped = assembly.with_role_fmu(role, table[choice])
        for comp, names in dropped.items():
            if names and warn:
                warn(f"{role} {choice}: {comp} does not declare {', '.join(names)}; dropped")
    return assembly


def build_assembly(f: Flight):
    """The Assembly object a Flight describes (checked later by the master)."""
    from orchestrator.cosim.load import load_assembly

    a = load_assembly(f.assembly, fmu_dir=f.fmu_dir, check=False)
    return swap_roles(a, f.position, f.attitude)


def fly(f: Flight, progress: bool = False):
    """Run one flight; returns the record (raises SimulationError on failure)."""
    from orchestrator.cosim import master

    return master.run(build_assembly(f), params=dict(f.params) or None, t_end=f.t_end,
                      dt=f.dt, ordering=f.ordering, record=f.record, progress=progress)


def log(msg: str) -> None:
    """Progress lines go to stderr, results to files."""
    print(msg, file=sys.stderr, flush=True)

