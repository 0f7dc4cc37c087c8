"""The fixed-step co-simulation master: the Python API users call.

``run(path_or_assembly, ...)`` loads (any assembly format), applies the overrides of
one :class:`RunOptions`, checks, runs and returns the record; :func:`prepare` is the
first half (a :class:`CheckedAssembly`, nothing instantiated), :func:`simulate` and
:func:`execute` (:mod:`orchestrator.cosim.execution`) the second. The timing, the start
and the record's rows are stated once, in docs/cosim.md (The master's contract; Record:
rows and columns); what moved where in issue 19 is in docs/cosim.md (Python API: what
changed).
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from orchestrator.cosim.description.extraction import extract_fmu
from orchestrator.cosim.description.model import FMUFormatError, check_runnable
from orchestrator.cosim.execution import (
    Interrupted,
    Outcome,
    SimulationError,
    StopFlag,
    execute,
    signal_name,
    simulate,
)
from orchestrator.cosim.instance import FMUInstance  # noqa: F401 - kept for users' code
from orchestrator.cosim.observers.record_buffer import (
    CHUNK_ROWS,
    check_record_fits,
    csv_bytes,
    record_bytes,
    record_dtype,
)
from orchestrator.cosim.system.checks import CheckedAssembly, check_assembly
from orchestrator.cosim.system.errors import AssemblyError
from orchestrator.cosim.system.load import load_assembly
from orchestrator.cosim.system.model import Assembly

__all__ = [
    "CHUNK_ROWS",
    "Interrupted",
    "Outcome",
    "RunOptions",
    "SimulationError",
    "StopFlag",
    "check_record_fits",
    "csv_bytes",
    "execute",
    "prepare",
    "record_bytes",
    "record_dtype",
    "run",
    "signal_name",
    "simulate",
    "step_alias",
]


@dataclass(frozen=True, init=False)
class RunOptions:
    """One run request: overrides applied to an assembly before a run (None: keep the
    assembly's).

    Attributes
    ----------
    params : Mapping[str, object] or None
        ``{"component.parameter": value}``.
    t_end, step : float or None
        End time and base communication step h, s.
    ordering : str or None
        ``"gauss-seidel"`` or ``"jacobi"``.
    fmu_dir : str or PathLike or None
        Folder of the FMU files.
    record : sequence of str or None
        Record patterns (``"plant.*"``, ``"position.T"``).
    progress : bool
        Show a tqdm bar on stderr.

    ``dt=`` is accepted as a deprecated alias of ``step=`` (DeprecationWarning), and so is
    the attribute ``.dt``.
    """

    params: Mapping[str, object] | None
    t_end: float | None
    step: float | None
    ordering: str | None
    fmu_dir: str | os.PathLike | None
    record: Sequence[str] | None
    progress: bool

    def __init__(self, params: Mapping[str, object] | None = None, t_end: float | None = None,
                 step: float | None = None, ordering: str | None = None,
                 fmu_dir: str | os.PathLike | None = None, record: Sequence[str] | None = None,
                 progress: bool = False, *, dt: float | None = None) -> None:
        step = step_alias(step, dt, "RunOptions")
        for name, value in (("params", params), ("t_end", t_end), ("step", step),
                            ("ordering", ordering), ("fmu_dir", fmu_dir), ("record", record),
                            ("progress", progress)):
            object.__setattr__(self, name, value)

    @property
    def dt(self) -> float | None:
        """Deprecated alias of :attr:`step`."""
        warnings.warn("RunOptions.dt is deprecated: use RunOptions.step", DeprecationWarning,
                      stacklevel=2)
        return self.step


def step_alias(step: float | None, dt: float | None, where: str) -> float | None:
    """``step``, or the deprecated ``dt`` given instead (a DeprecationWarning names ``where``).

    Raises
    ------
    TypeError
        When both are given with different values.
    """
    if dt is None:
        return step
    warnings.warn(f"{where}(dt=...) is deprecated: use step=", DeprecationWarning, stacklevel=3)
    if step is not None and step != dt:
        raise TypeError(f"{where}: step={step!r} and its deprecated alias dt={dt!r} differ")
    return dt


def prepare(assembly: Assembly | str | os.PathLike, options: RunOptions) -> CheckedAssembly:
    """Load (if a path), apply the overrides and check an assembly; nothing is instantiated.

    Each FMU must have a binary for this platform, and is unpacked (once per process,
    within the archive limits, docs/cosim.md): a broken archive is refused here, before
    any file of a run is written.

    Returns
    -------
    CheckedAssembly

    Raises
    ------
    AssemblyError
    """
    if not isinstance(assembly, Assembly):
        assembly = load_assembly(Path(assembly), fmu_dir=options.fmu_dir, check=False)
    elif options.fmu_dir is not None:
        assembly = assembly.with_fmu_dir(options.fmu_dir)
    if options.params:
        assembly = assembly.with_parameters(options.params)
    if options.t_end is not None or options.step is not None or options.ordering is not None:
        assembly = assembly.with_experiment(
            t_end=options.t_end, step=options.step, ordering=options.ordering
        )
    if options.record is not None:
        assembly = assembly.with_record(options.record)
    checked = check_assembly(assembly)
    for name, info in checked.infos.items():  # a library this machine can load, unpacked
        try:  # within the archive limits (once per process): refused before any run
            check_runnable(info)
            extract_fmu(info.path)
        except FMUFormatError as exc:
            raise AssemblyError(f"component {name!r}: {exc}") from None
    return checked


def run(
    assembly: Assembly | str | os.PathLike,
    params: Mapping[str, object] | None = None,
    t_end: float | None = None,
    step: float | None = None,
    ordering: str | None = None,
    fmu_dir: str | os.PathLike | None = None,
    record: Sequence[str] | None = None,
    progress: bool = False,
    *,
    stop: StopFlag | None = None,
    dt: float | None = None,
) -> np.ndarray:
    """Run an assembly and return its record.

    Parameters
    ----------
    assembly : Assembly, str or PathLike
        An assembly, or the path of an assembly file.
    params : Mapping[str, object], optional
        Parameter overrides, ``{"plant.m": 1.2}``.
    t_end, step : float, optional
        End time and base communication step h, s.
    ordering : {"gauss-seidel", "jacobi"}, optional
    fmu_dir : str or PathLike, optional
        Folder of the FMU files.
    record : sequence of str, optional
        Record patterns, replacing the assembly's.
    progress : bool
        Show a tqdm progress bar on stderr (updated every 1000 steps).
    stop : StopFlag, optional
        Read once per step (see :func:`execute`); a stopped run raises
        :class:`Interrupted`.

    Returns
    -------
    numpy.ndarray
        Structured array, fields ``time`` and ``component.output`` (docs/cosim.md,
        Record: rows and columns).

    Raises
    ------
    AssemblyError
        Before any FMU is instantiated.
    SimulationError
        With ``.result`` holding the rows recorded so far.
    Interrupted
        When ``stop`` stopped the run (``.result``: the rows recorded): a record that
        ends early is never returned as if it were whole.

    ``dt=`` is a deprecated alias of ``step=`` (DeprecationWarning).
    """
    step = step_alias(step, dt, "run")
    options = RunOptions(params, t_end, step, ordering, fmu_dir, record, progress)
    return simulate(prepare(assembly, options), progress=progress, stop=stop)

